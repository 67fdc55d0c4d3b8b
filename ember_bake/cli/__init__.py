"""The ``ember-bake`` command line: parses flags and calls the library, nothing else. One module per
subcommand (``bake``, ``inspect``: validate and info, ``preview``: preview and export, ``wedge``, ``study``);
what they share (``--quality``, ``--set``, ``--frames``, threads, logging) is in ``options``.

Exit codes: 0 done; 2 bad scene or arguments; 3 I/O problem; 4 the simulation became non-finite;
130/143 interrupted by SIGINT/SIGTERM (the bake is resumable with ``--resume``); 1 an internal error.
"""
from __future__ import annotations

import sys

import click

from ember_bake import __version__
from ember_bake.errors import EmberBakeError

EXIT_OK, EXIT_SCENE, EXIT_IO = 0, 2, 3


class _DefaultToBake(click.Group):
    """``ember-bake SCENE.yaml`` is ``ember-bake bake SCENE.yaml``."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["bake"] + list(args)
        return super().parse_args(ctx, args)


@click.group(cls=_DefaultToBake, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ember-bake")
def cli():
    """Bake fire with flying embers from a YAML scene into OpenVDB volumes and an HDF5 ember archive.

    ember-bake SCENE.yaml is the same as ember-bake bake SCENE.yaml.
    """


def main(argv=None) -> None:
    """Entry point: runs the CLI and turns user-facing errors into messages and exit codes."""
    try:
        code = _run(argv)
    except KeyboardInterrupt:  # a further Ctrl-C while the message of the first was being printed
        code = 130
    if code in (130, 143):
        # The process is ending: a late Ctrl-C (a second one a few ms after the first) must not turn the exit
        # code into a death by signal, which a farm scheduler reads as a crash rather than "resumable".
        _ignore_interrupts()
    sys.exit(code)


def _ignore_interrupts() -> None:
    import signal

    for number in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(number, signal.SIG_IGN)
        except ValueError:  # not the main thread (main() called from a worker): nothing to protect
            pass


def _run(argv) -> int:
    """Runs the CLI; returns the exit code (the messages are printed here)."""
    try:
        cli.main(args=argv, prog_name="ember-bake", standalone_mode=False)
    except click.exceptions.Abort:
        _ignore_interrupts()
        click.echo("ember-bake: aborted", err=True)
        return 130
    except click.ClickException as error:
        error.show()
        return EXIT_SCENE if error.exit_code == 2 else error.exit_code
    except click.exceptions.Exit as done:
        return done.exit_code
    except EmberBakeError as error:
        if error.exit_code in (130, 143):
            _ignore_interrupts()
        click.echo(f"ember-bake: error: {error}", err=True)
        return error.exit_code
    except KeyboardInterrupt:
        _ignore_interrupts()
        click.echo("ember-bake: interrupted", err=True)
        return 130
    except OSError as error:
        where = f"{error.filename}: " if getattr(error, "filename", None) else ""
        click.echo(f"ember-bake: error: {where}{error.strerror or error}", err=True)
        return EXIT_IO
    return EXIT_OK



def _register() -> None:
    from ember_bake.cli import bake, inspect, preview, study, wedge

    for command in (bake.bake, inspect.validate, inspect.info, preview.preview, preview.export, wedge.wedge,
                    study.study):
        cli.add_command(command)


_register()
