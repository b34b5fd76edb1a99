"""MuJoCo simulation of the caxixi: scenes (robot and free-flying target), the
window runner and impact extraction."""
