"""Reading and writing files: VRProEP logs, JSON text, atomic output."""
