"""Playback of motions on the humanoid: kinematic (set qpos) and physical (PD + contact)."""
