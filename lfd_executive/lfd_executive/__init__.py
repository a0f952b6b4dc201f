"""DMP planner, learning pipeline, FSA executive and the lfd command line (Niekum 2013 Algorithms 4 and 5)."""
