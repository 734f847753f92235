"""The chapter 7 tracking figures: nine waypoints (Fig 7.14), the pirouette
(Fig 7.19), the square circuit (Figs 7.20-7.21) and an imported .trj.

Each figure is a scenario in ``diagrams/`` run through `cmd_drake.runner`
(plant, TVLQR, trajectory source; Meshcat replay with the waypoints and the
planned path drawn; ``tracking.png`` in the layout of Figs 7.18-7.19, and
``summary.json``).  Fig 7.14 additionally gets ``fig_7_14.png``: the
trapezoidal minimum-time profiles (blue) and the full-degree smooth flat outputs
(red) with the subsegment boundaries (dashed) and the waypoints.

    python examples/trajectory_figures.py                   # all, into out/examples/figures
    python examples/trajectory_figures.py --figure 7.19
    python examples/trajectory_figures.py --trj ../shared/data/trajectories/circle.trj
    python examples/trajectory_figures.py --smoke           # short headless runs (tests)
"""

import argparse
import dataclasses
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
FIGURES = {"7.14": "nine_waypoints", "7.19": "pirouette", "7.20": "square", "trj": "track_trj"}


def plot_fig_7_14(reference_config, path):
    """Trapezoidal (stage 1) vs full-degree (stage 2) flat outputs, Fig 7.14."""
    from matplotlib.figure import Figure

    from cmd_drake.fileio import save_figure
    ref = reference_config.trajectory()
    info = ref.planning
    plan = info["plan"]
    timing = plan.timing
    t0 = info["waypoints"][0].t
    t = np.linspace(0.0, timing.total_duration, 4000)
    fig = Figure(figsize=(10, 7))
    axes = fig.subplots(3, 2, sharex=True)
    wt = np.array([w.t for w in info["waypoints"]]) - t0
    for i, name in enumerate(("S_1", "S_2")):
        vel, acc = timing.profile(i, t)
        pos = timing.waypoints[0, i] + np.concatenate(
            [[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(t))])
        S = plan.trajectories[i]
        smooth = [S.derivative(k).vector_values(t + t0)[0] if k else S.vector_values(t + t0)[0]
                  for k in range(3)]
        for row, (trap, label) in enumerate(((pos, f"${name}$"), (vel, f"$\\dot {name}$"),
                                             (acc, f"$\\ddot {name}$"))):
            ax = axes[row, i]
            ax.plot(t, trap, color="C0", lw=1.3)
            ax.plot(t, smooth[row], color="C3", lw=1.3)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            edges = np.concatenate([[0.0], np.cumsum(plan.subsegment_durations[i].ravel())])
            for e in edges:
                ax.axvline(e, color="0.6", ls="--", lw=0.6)
        axes[0, i].plot(wt, timing.waypoints[:, i], "ko", ms=4)
    for ax in axes[-1]:
        ax.set_xlabel(r"$t$ (s)")
    fig.suptitle(f"Fig 7.14: minimum-time trapezoidal (blue) and optimally smooth (red, "
                 f"stage 2: {reference_config.smooth}), v = {reference_config.v_max:g}, "
                 f"a = {reference_config.a_max:g}; T = {timing.total_duration:.2f} s")
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv=None):
    from cmd_drake.runner import run_scenario
    from cmd_drake.scenario import load_scenario
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", choices=sorted(FIGURES) + ["all"], default="all")
    parser.add_argument("--trj", default=None, help="a .trj file for the 'trj' figure "
                        "(default: diagrams/track_trj.yaml's gap1.trj)")
    parser.add_argument("--out", default="out/examples/figures", help="output folder")
    parser.add_argument("--smoke", "--headless", action="store_true", dest="smoke",
                        help="Fig 7.14's plan and a 0.3 s pirouette only (tests)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    names = ["7.14", "7.19"] if args.smoke else (
        sorted(FIGURES) if args.figure == "all" else [args.figure])
    for key in names:
        scenario = load_scenario(REPO / "diagrams" / f"{FIGURES[key]}.yaml")
        if key == "trj" and not args.trj:
            # diagrams/track_trj.yaml names its file relative to the repository root
            ref = dataclasses.replace(scenario.reference,
                                      file=str(REPO / scenario.reference.file))
            scenario = scenario.replace(reference=ref)
        if key == "trj" and args.trj:
            from cmd_drake.config.trajectories import TrajectoryFileReference
            ref = TrajectoryFileReference(file=str(Path(args.trj).resolve()))
            traj = ref.trajectory(scenario.plant)
            scenario = scenario.replace(reference=ref, duration=traj.duration + 0.5,
                                        initial_state=list(traj.initial_state),
                                        name=f"track_{Path(args.trj).stem}")
        folder = out / scenario.name
        if key == "7.14":
            print(f"Fig 7.14: {plot_fig_7_14(scenario.reference, folder / 'fig_7_14.png')}")
            if args.smoke:
                continue
        result = run_scenario(scenario, out_dir=folder, duration=0.3 if args.smoke else None)
        s = result.summary
        print(f"{key} {scenario.name}: rms {1000 * s['rms_position_error_m']:.2f} mm, final "
              f"{1000 * s['final_position_error_m']:.2f} mm, max |theta_p| "
              f"{s['max_abs_theta_p_rad']:.3f} rad, max |tau| {s['max_abs_tau_Nm']:.4f} N m "
              f"-> {folder}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
