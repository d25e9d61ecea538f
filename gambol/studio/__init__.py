"""gambol studio: author poses and pose sequences on the live simulated character (docs/studio.md)."""
