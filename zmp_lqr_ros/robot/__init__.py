"""Atlas-like robot model, leg kinematics and the whole-body walking controller."""
