"""Every ``--help`` reads as plain wrapped text, and what it counts and names is true."""

from __future__ import annotations

from contextlib import redirect_stdout
import io
import os
import re
from unittest import mock

from dyngrid_ros.core.rules import CELL_RULES
from dyngrid_ros.tools.cli import main, plain_text
import pytest

#: reST left in a text: ``literal``, :mod:`role`, a `reference`.
MARKUP = re.compile(r'``|:[a-z]+:`|`[^`\s]')
WIDTH = 80


def _help(argv: list[str]) -> str:
    """Give what ``dyngrid ARGV --help`` prints on a terminal 80 columns wide."""
    out = io.StringIO()
    with mock.patch.dict(os.environ, COLUMNS=str(WIDTH)), redirect_stdout(out):
        with pytest.raises(SystemExit) as done:
            main([*argv, '--help'])
    assert done.value.code == 0
    return out.getvalue()


def _commands() -> list[str]:
    """List the subcommands, as ``dyngrid --help`` lists them."""
    return re.findall(r'^    ([a-z_]+) ', _help([]), flags=re.MULTILINE)


def test_there_are_subcommands_to_check():
    assert {'process', 'compare', 'convert', 'demo', 'play', 'bench', 'tune'} <= set(_commands())


@pytest.mark.parametrize('command', _commands())
def test_a_subcommands_help_has_no_markup_and_is_wrapped(command):
    text = _help([command])
    assert not MARKUP.search(text), MARKUP.search(text).group(0) + ' in ' + text
    usage_end = text.index('\n\n')
    for line in text[usage_end:].splitlines():
        # Only an option's own choices (--rule {a,b,...}) or an example may run longer.
        if len(line) > WIDTH:
            assert '{' in line or line.lstrip().startswith('dyngrid '), line


@pytest.mark.parametrize('node', ['mapper', 'avoider'])
def test_the_nodes_help_has_no_markup(node, capsys):
    from importlib import import_module
    module = import_module(f'dyngrid_ros.nodes.{node}')
    assert module.main(['--help']) == 0
    text = capsys.readouterr().out
    assert not MARKUP.search(text), text


def test_demo_help_counts_the_rules_it_runs():
    text = ' '.join(_help(['demo']).split())
    words = ('one two three four five six seven eight nine ten').split()
    assert f'compare the {words[len(CELL_RULES) - 1]} rules ({", ".join(CELL_RULES)}) and ' \
           'the nav2 baseline' in text
    assert 'six rules' not in text


@pytest.mark.parametrize('text, plain', [
    ('``dyngrid process``: on ``--cloud-topic``', 'dyngrid process: on --cloud-topic'),
    ('(:mod:`dyngrid_ros.data_io.rosaria`)', '(dyngrid_ros.data_io.rosaria)'),
    (':class:`~dyngrid_ros.core.sonar.SonarParams` and :meth:`~a.B.paper`',
     'SonarParams and paper'),
])
def test_plain_text_drops_the_markup(text, plain):
    assert plain_text(text) == plain
