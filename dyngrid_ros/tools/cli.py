"""
The ``dyngrid`` command: one subcommand per module of :mod:`dyngrid_ros.tools`.

Each tool module defines ``register(subparsers)``, which adds its parser and
sets ``func`` to a callable taking the parsed arguments and returning the exit
status. Adding a subcommand means adding one module.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import sys
import textwrap
from typing import Sequence

from dyngrid_ros import __version__, tools
from dyngrid_ros.core.params import ParamError

__all__ = ['PlainHelpFormatter', 'TOOLS_DEPENDENCIES', 'build_parser', 'main', 'plain_text']

#: What the tools need beyond the node's dependencies (setup.py's extra "tools").
TOOLS_DEPENDENCIES = ('rosbags', 'matplotlib', 'tqdm')


#: reST roles of the docstrings (:mod:`a.b`, :class:`~a.b.C`) and inline literals (``x``).
_ROLE = re.compile(r':[a-z]+:`~?([^`]+)`')
_LITERAL = re.compile(r'``([^`]+)``')


def plain_text(text: str) -> str:
    """Give a docstring's text as plain text: ``x`` is x, :mod:`a.b` is a.b, :class:`~a.C` is C."""
    def role(match: re.Match[str]) -> str:
        target = match.group(1)
        return target.rsplit('.', 1)[-1] if match.group(0).split('`')[1].startswith('~') \
            else target
    return _LITERAL.sub(r'\1', _ROLE.sub(role, text))


class PlainHelpFormatter(argparse.HelpFormatter):
    """
    Help as plain wrapped text, whatever the docstrings it is made of hold.

    reST markup is dropped; a description's paragraphs are wrapped to the
    terminal, except those that are laid out (a line indented or a list item
    ``- ...``), which are kept as they are: tables of scenes, examples.
    """

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        paragraphs = re.split(r'\n\s*\n', plain_text(text).strip('\n'))
        out = []
        for paragraph in paragraphs:
            lines = paragraph.splitlines()
            if any(line[:1].isspace() or line.startswith('- ') for line in lines):
                out.append('\n'.join(indent + line.rstrip() for line in lines))
            else:
                out.append(textwrap.fill(' '.join(line.strip() for line in lines), width,
                                         initial_indent=indent, subsequent_indent=indent,
                                         break_on_hyphens=False))
        return '\n\n'.join(out)

    def _split_lines(self, text: str, width: int) -> list[str]:
        # Not at the hyphens of option names (--cloud-topic).
        return textwrap.wrap(re.sub(r'\s+', ' ', plain_text(text)).strip(), width,
                             break_on_hyphens=False)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every tool's subcommand."""
    parser = argparse.ArgumentParser(
        prog='dyngrid',
        description='Dynamic occupancy grids from sonar: measure, simulate, replay, benchmark.')
    parser.add_argument('--version', action='version', version=f'dyngrid {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for info in sorted(pkgutil.iter_modules(tools.__path__), key=lambda i: i.name):
        if info.name.startswith('_'):
            continue
        module = importlib.import_module(f'{tools.__name__}.{info.name}')
        register = getattr(module, 'register', None)
        if register is not None:
            register(sub)
    for command in sub.choices.values():
        command.formatter_class = PlainHelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``dyngrid``; bad parameters end with one line on stderr and status 2."""
    try:
        parser = build_parser()
    except ModuleNotFoundError as error:
        if (error.name or '').partition('.')[0] not in TOOLS_DEPENDENCIES:
            raise
        # A machine with the node's dependencies only (rosdep): say what is missing.
        print(f'dyngrid: error: {error.name} is not installed: the dyngrid tools need '
              f'{" and ".join(TOOLS_DEPENDENCIES)} (pip install -e ".[tools]" in a venv, '
              f'see the README)', file=sys.stderr)
        return 1
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParamError as error:
        print(f'dyngrid {args.command}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'dyngrid {args.command}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``dyngrid ... | head``): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == '__main__':
    sys.exit(main())
