"""The command table: each command is imported only when it runs.

``muas --help`` lists commands from this table without importing PyTorch,
JSBSim or numba, so it answers at once.
"""

from __future__ import annotations

import importlib

import click

COMMANDS: dict[str, tuple[str, str]] = {
    "info": ("muas.cli.data_commands:info", "Validate trajectory tables and summarise them."),
    "import-adsb": (
        "muas.cli.data_commands:import_adsb",
        "Import ADS-B state vectors (OpenSky / traffic) into a trajectory table.",
    ),
    "generate": (
        "muas.cli.data_commands:generate",
        "Generate a six-degree-of-freedom maneuver dataset with JSBSim.",
    ),
    "train": (
        "muas.cli.prediction_commands:train",
        "Train the CNN, LSTM and EKF-LSTM and calibrate CV, CTR and EKF.",
    ),
    "evaluate": (
        "muas.cli.prediction_commands:evaluate",
        "Score every model on held-out trajectories: Table 2.",
    ),
    "risk": (
        "muas.cli.risk_commands:risk",
        "Collision probability of two trajectories over time (dispersion cones).",
    ),
    "simulate": (
        "muas.cli.simulation_commands:simulate",
        "Fly one encounter closed-loop and draw the avoidance.",
    ),
    "campaign": (
        "muas.cli.simulation_commands:campaign",
        "Run many encounters per noise level and method: Table 3.",
    ),
    "airspace": (
        "muas.cli.airspace_command:airspace",
        "Many UAVs and manned aircraft at once: muas against MVP and ORCA.",
    ),
    "sample-traffic": (
        "muas.cli.traffic_commands:sample_traffic",
        "Sample manned-aircraft tracks from an MIT LL encounter model.",
    ),
    "bench": ("muas.cli.bench_command:bench", "Time muas' operations and write bench.json."),
    "demo": ("muas.cli.demo_command:demo", "Run the pipeline end to end on embedded defaults."),
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *COMMANDS})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMANDS:
            module, _, attribute = COMMANDS[cmd_name][0].partition(":")
            command = getattr(importlib.import_module(module), attribute)
            assert isinstance(command, click.Command)
            return command
        return super().get_command(ctx, cmd_name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in sorted(COMMANDS)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)
