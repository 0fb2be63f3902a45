"""Pictures: volumes, intrinsic spaces, skeleton curves, the paper's Figs. 2-6 and animations (matplotlib)."""

from .animation import animate, mp4_available
from .motion import figure_motion
from .paper import figure_cylinders, figure_intrinsic, figure_limb_split, figure_shells, write_frame_figures
from .plotting import FRONT, SIDE, body_colour, draw_bodies
from .volumes import plot_volumes

__all__ = [
    "FRONT",
    "SIDE",
    "plot_volumes",
    "figure_intrinsic",
    "figure_shells",
    "figure_limb_split",
    "figure_cylinders",
    "figure_motion",
    "write_frame_figures",
    "animate",
    "mp4_available",
    "body_colour",
    "draw_bodies",
]
