"""sim_scenes."""
