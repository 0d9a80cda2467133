"""Real perception models through transformers: GroundingDINO / OWLv2 boxes, SAM-family
masks, CLIP embeddings. Nothing here is imported by the simulator path."""
