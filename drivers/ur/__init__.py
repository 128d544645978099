"""Universal Robots e-Series arm through ``ur-rtde`` (RTDEControlInterface / RTDEReceiveInterface)."""
