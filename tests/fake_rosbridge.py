"""A small fake rosbridge server on loopback that speaks rosbridge's JSON protocol
(advertise, subscribe, publish) over a simulator: it publishes the simulator's view as
sensor_msgs/CompressedImage or Image, its depth as a 16UC1 Image and its pose as
nav_msgs/Odometry, and turns the twists published on cmd_vel into simulator steps (the
distance or angle commanded between the first non-zero twist and the zero twist, rounded
to whole steps)."""

from __future__ import annotations

import base64
import json
import math
import threading
import time
from typing import Any

import cv2
import numpy as np
from websockets.sync.server import ServerConnection, serve

from ranger.envs.robot.sim_bridge import steps_for_velocity
from ranger.envs.sim.env import SimEnv


class FakeRosbridge:
    def __init__(self, env: SimEnv, port: int, period_s: float = 0.05) -> None:
        self.env = env
        self.port = port
        self.period_s = period_s
        self.lock = threading.Lock()
        self.subscriptions: dict[str, str] = {}
        self.advertised: dict[str, str] = {}
        self.twists: list[dict[str, Any]] = []
        self.zero_twists = 0
        self._motion_start: float | None = None
        self._motion: tuple[float, float] = (0.0, 0.0)
        self._server: Any = None
        self._threads: list[threading.Thread] = []

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self) -> None:
        self._server = serve(self._handle, "127.0.0.1", self.port)
        t = threading.Thread(target=self._server.serve_forever, daemon=True)
        t.start()
        self._threads.append(t)

    def stop(self) -> None:
        if self._server is not None:
            self._server.shutdown()
            self._server = None

    def _handle(self, ws: ServerConnection) -> None:
        done = threading.Event()
        pub = threading.Thread(target=self._publish_loop, args=(ws, done), daemon=True)
        pub.start()
        try:
            for raw in ws:
                doc = json.loads(raw)
                op = doc.get("op")
                with self.lock:
                    if op == "subscribe":
                        self.subscriptions[doc["topic"]] = doc.get("type", "")
                    elif op == "advertise":
                        self.advertised[doc["topic"]] = doc["type"]
                    elif op == "publish" and doc["topic"] in self.advertised:
                        self._on_twist(doc["msg"])
        except Exception:
            pass
        finally:
            done.set()

    def _on_twist(self, msg: dict[str, Any]) -> None:
        self.twists.append(msg)
        tw = msg.get("twist", msg)
        v, w = float(tw["linear"]["x"]), float(tw["angular"]["z"])
        now = time.monotonic()
        if v != 0.0 or w != 0.0:
            if self._motion_start is None:
                self._motion_start, self._motion = now, (v, w)
            return
        self.zero_twists += 1
        if self._motion_start is None:
            return
        elapsed = now - self._motion_start
        self._motion_start = None
        v, w = self._motion
        for a in steps_for_velocity(self.env, v, w, elapsed):
            self.env.act(a)

    def _messages(self) -> list[dict[str, Any]]:
        with self.lock:
            subs = dict(self.subscriptions)
            frame = self.env.observe()
            depth = self.env.privileged.render().depth_m
            st = self.env.privileged.state
        out = []
        for topic, typ in subs.items():
            if typ == "nav_msgs/Odometry":
                q = {
                    "x": 0.0,
                    "y": 0.0,
                    "z": math.sin(st.yaw_rad / 2),
                    "w": math.cos(st.yaw_rad / 2),
                }
                msg = {
                    "pose": {
                        "pose": {"position": {"x": st.x_m, "y": st.y_m, "z": 0.0}, "orientation": q}
                    }
                }
            elif topic.endswith("depth/image_raw"):
                mm = np.where(np.isfinite(depth), np.round(depth * 1000), 0).astype("<u2")
                h, w = mm.shape
                msg = {
                    "height": h,
                    "width": w,
                    "encoding": "16UC1",
                    "step": 2 * w,
                    "data": base64.b64encode(mm.tobytes()).decode(),
                }
            elif typ == "sensor_msgs/CompressedImage":
                _, buf = cv2.imencode(".jpg", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
                msg = {"format": "jpeg", "data": base64.b64encode(buf.tobytes()).decode()}
            else:
                h, w = frame.rgb.shape[:2]
                msg = {
                    "height": h,
                    "width": w,
                    "encoding": "rgb8",
                    "step": 3 * w,
                    "data": base64.b64encode(frame.rgb.tobytes()).decode(),
                }
            out.append({"op": "publish", "topic": topic, "msg": msg})
        # the image goes last so that its depth and pose are already there
        out.sort(key=lambda d: "image" in d["topic"] and "depth" not in d["topic"])
        return out

    def _publish_loop(self, ws: ServerConnection, done: threading.Event) -> None:
        while not done.wait(self.period_s):
            try:
                for m in self._messages():
                    ws.send(json.dumps(m))
            except Exception:
                return
