"""``muas`` entry point: error handling, logging, and the command group.

Exit codes: 0 success; 2 bad usage or bad input (one message on stderr, no
traceback unless ``--debug``); 1 an unexpected internal error; 130 interrupted.
"""

from __future__ import annotations

import logging
import sys
import traceback
from collections.abc import Sequence

import click

from muas import __version__
from muas.cli.commands import LazyGroup
from muas.errors import MuasInputError

log = logging.getLogger("muas")


@click.group(
    cls=LazyGroup,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
    epilog="Run 'muas COMMAND --help' for a command's options and an example.",
)
@click.version_option(__version__, prog_name="muas")
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.option("-v", "--verbose", count=True, help="More log output on stderr (-vv for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors on stderr.")
def cli(debug: bool, verbose: int, quiet: bool) -> None:
    """muas: manned-unmanned aircraft safety.

    Predict trajectories, estimate collision risk, avoid conflicts and run
    encounter campaigns (after Pan et al., Drones 2026, 10(2), 89).
    """
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 or debug else logging.INFO)
    logging.basicConfig(stream=sys.stderr, level=level, format="muas: %(message)s", force=True)


def main(argv: Sequence[str] | None = None) -> None:
    """Run the command line; never returns (exits with the command's code)."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    try:
        code = cli.main(args=args, prog_name="muas", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("muas: interrupted", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except MuasInputError as exc:
        if debug:
            traceback.print_exc()
        click.echo(f"muas: error: {exc}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        click.echo("muas: interrupted", err=True)
        sys.exit(130)
    except Exception as exc:
        if debug:
            traceback.print_exc()
        click.echo(
            f"muas: internal error: {type(exc).__name__}: {exc} (rerun with --debug for details)",
            err=True,
        )
        sys.exit(1)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
