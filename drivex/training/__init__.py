"""Training loops: the saliency model G (supervised) and the accident-anticipation agent (RL)."""
