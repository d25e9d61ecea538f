"""Reactive controllers on the `reactive` layer: balance (ankle, hip, stepping), protective fall, get up."""
