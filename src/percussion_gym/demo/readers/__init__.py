"""Readers (and writers where the format is ours) that turn recordings into a
:class:`~percussion_gym.demo.demonstration.Demonstration`."""
