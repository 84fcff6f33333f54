"""The dashcam environment: observation (attention), bottom-up cache, and the batched episode loop."""
