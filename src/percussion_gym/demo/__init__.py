"""Demonstrations: the recorded motion of the instrument, its readers and writers,
the synthetic performer, stream synchronisation and gap handling."""
