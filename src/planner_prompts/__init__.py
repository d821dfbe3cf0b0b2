"""planner_prompts."""
