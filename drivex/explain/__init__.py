"""Explanation records: what the agent saw, where it looked and what it scored, per step."""
