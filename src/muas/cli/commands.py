"""Registers every command on the ``muas`` group."""

from __future__ import annotations

import click

from muas.cli import (
    bench_command,
    data_commands,
    demo_command,
    prediction_commands,
    risk_commands,
)


def register(group: click.Group) -> None:
    """Add all commands to ``group``."""
    for module in (data_commands, prediction_commands, risk_commands, bench_command, demo_command):
        for command in module.COMMANDS:
            group.add_command(command)
