"""Command-line tools: simulate, analyze, bringup, demo, and the plots they draw."""
