"""The small Ta-DAH budget of the tests that run whole designs (as a config and a command)."""

#: A small budget: 3 grid values per link, 2 Nelder-Mead evaluations, one base, short search.
SMALL = dict(
    duration=2.0,
    dt=0.02,
    grid_step=0.125,
    nm_maxfev=2,
    random_trajectories=1,
    form_factors=("24U",),
    mounts=("face_centre",),
    duration_sweep=(2.0,),
    max_duration=20.0,
    duration_search_max=40.0,
    usd=False,
    plots=False,
)


def small_command(out, *, mission="pm", joints="5", duration="2.0", dt="0.02", maxfev="2"):
    """``spacebot tadah`` arguments of :data:`SMALL`'s budget into ``out`` (the mounts and the
    duration sweep at their defaults: no command-line options)."""
    return [
        *("tadah", "--mission", mission, "--joints", joints, "--out", str(out)),
        *("--duration", duration, "--dt", dt, "--grid-step", "0.125", "--maxfev", maxfev),
        *("--random-trajectories", "1", "--form-factors", "24U", "--max-duration", "20"),
        *("--duration-search-max", "40", "--no-progress", "--no-usd", "--no-plots"),
    ]
