"""The command line: `coop-manip run | scenarios | inspect | plot | render | sweep`."""
