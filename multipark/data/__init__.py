"""Training samples: features (what the model sees) and targets (what it learns), built apart."""
