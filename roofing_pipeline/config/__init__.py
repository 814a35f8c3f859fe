"""Configuration records read by several steps: the session file and the export settings.

Below dataset/, session/ and report/, which read them; above markers/, model/ and ik/, whose
settings records they hold."""
