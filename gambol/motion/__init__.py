"""Motion in and out of gambol (docs/motion.md): export a recorded run as BVH, glTF binary or a Rerun
recording (`gambol export`), and import a BVH clip as a pose sequence and a streamed reference
(`gambol mocap import`)."""
