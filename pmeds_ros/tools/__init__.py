"""Command-line tools: scenario, report, edw_map, bringup, teleop."""
