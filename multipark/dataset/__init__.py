"""The training-data engine: scenes → expert solutions → sharded samples (resumable)."""
