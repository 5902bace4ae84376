"""Views of a run, made from its log only: headless video and the paper's figures.

Importing this package does not import ``mujoco`` (nor matplotlib): the video
functions call :func:`select_backend` first, so ``MUJOCO_GL`` is chosen before
MuJoCo binds its OpenGL context. A caller that imports ``mujoco`` itself and
wants rendering should call :func:`select_backend` before that import.
"""

from umsnn_mj.viz.figures import figure_specs, plot_files, plot_logs
from umsnn_mj.viz.gl import GLBackendError, backend_available, select_backend
from umsnn_mj.viz.video import (
    bench_render,
    format_bench,
    format_render_stats,
    frame_count,
    render_file,
    render_frames,
    render_log,
    synthetic_log,
)

__all__ = [
    "GLBackendError",
    "backend_available",
    "bench_render",
    "figure_specs",
    "format_bench",
    "format_render_stats",
    "frame_count",
    "plot_files",
    "plot_logs",
    "render_file",
    "render_frames",
    "render_log",
    "select_backend",
    "synthetic_log",
]
