"""Batch runs and tuning: many lockstep runs of one launch file, on a local pool or a Ray cluster
(`gambol batch`, `gambol tune`; docs/batch.md)."""
