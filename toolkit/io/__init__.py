"""Reading and writing files: VRProEP logs, atomic output."""
