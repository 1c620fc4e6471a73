"""Every numeric option of every command of both CLIs, at -1, 0 and 10**30: each either runs or
says one line `Error: …` with exit code 2 (never a traceback).

The options are discovered from the click objects, so a new option or command is covered
without editing this file (a new command with numeric options needs tiny arguments in `BASE`).
A value the validation layer refuses fails while click parses, before any work; a value it
accepts runs for real on tiny inputs (one manual of two steps at 64 pixels)."""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from benchmark.cli import main as bench_main
from legoeca.assembly import Pose
from legoeca.cli import main as legoeca_main
from legoeca.genconfig import GenerateConfig
from legoeca.generate import run_generate
from legoeca.manual import ManualConfig
from legoeca.noise import NoiseConfig

VALUES = (-1, 0, 10**30)
NUMERIC = (click.types.IntParamType, click.types.FloatParamType)
CLIS = {"legoeca": legoeca_main, "legoeca-bench": bench_main}


class OriginAssembler:
    """Test-only assembler: every part at the origin, yaw 0 (cheap, and labels still vary)."""

    name = "origin-test"

    def __init__(self, renderer) -> None:
        self.renderer = renderer

    def assemble(self, step):
        return [Pose(0, 0, 0, 0) for _ in step.parts]


ASSEMBLER = f"{OriginAssembler.__module__}:OriginAssembler"
TINY_STEPS = ["--image-size", "64", "--no-progress"]

# Tiny arguments that make each command cheap; `{tmp}` and `{data}` are filled in per run.
BASE = {
    ("legoeca", "render-manual"): ["--out", "{tmp}/manual", "--size", "64"],
    ("legoeca", "generate"): [
        "--out",
        "{tmp}/data",
        "--manuals",
        "1",
        "--shard-size",
        "1",
        "--workers",
        "1",
        "--steps",
        "2-2",
        "--part-crop",
        "8",
        "--noise",
        "gaussian:copies=1",
        "--assembler",
        ASSEMBLER,
        *TINY_STEPS,
    ],
    ("legoeca", "show"): ["{data}", "--out", "{tmp}/show.png"],
    ("legoeca-bench", "train"): [
        *("scanet", "--data", "{data}", "-o", "config=tiny", "--out", "{tmp}/run", "--no-progress"),
    ],
    ("legoeca-bench", "report"): ["{run}", "--no-progress"],
    ("legoeca-bench", "run"): [
        "identity",
        "--out",
        "{tmp}/bench",
        "--manuals",
        "1",
        "--min-steps",
        "2",
        "--max-steps",
        "2",
        "--points-per-part",
        "5",
        "--pictures",
        "0",
        "--assembler",
        ASSEMBLER,
        *TINY_STEPS,
    ],
}


def _commands(group: click.Group, prefix: tuple[str, ...] = ()):
    """(path, command) of every leaf command under a click group, depth first."""
    for name, cmd in sorted(group.commands.items()):
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, (*prefix, name))
        else:
            yield (*prefix, name), cmd


def _numeric_cases():
    cases = []
    for cli, group in CLIS.items():
        for path, cmd in _commands(group):
            for param in cmd.params:
                if not isinstance(param.type, NUMERIC):
                    continue
                assert isinstance(param, click.Option), (
                    f"{cli} {' '.join(path)}: numeric argument {param.name}; extend this test"
                )
                for value in VALUES:
                    cases.append(
                        pytest.param(
                            cli,
                            path,
                            param.opts[0],
                            value,
                            id=f"{cli}-{path[-1]}-"
                            f"{param.opts[0]}={value if value < 10 else 'huge'}",
                        )
                    )
    return cases


CASES = _numeric_cases()


def test_the_discovery_finds_the_known_options():
    found = {(c.values[0], c.values[1][-1], c.values[2]) for c in CASES}
    for known in [
        ("legoeca", "render-manual", "--seed"),
        ("legoeca", "generate", "--manuals"),
        ("legoeca", "generate", "--workers"),
        ("legoeca", "show", "--example"),
        ("legoeca-bench", "run", "--points-per-part"),
    ]:
        assert known in found


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A two-manual dataset (one train, one val manual) for the commands that read one, and
    beside it (`{run}`) a benchmark run on its train manual for those that read a run."""
    out = tmp_path_factory.mktemp("numbers") / "data"
    config = GenerateConfig(
        manuals=2,
        shard_size=2,
        splits=(0.5, 0.5, 0.0),
        assembler=ASSEMBLER,
        noise=NoiseConfig(copies_min=1, copies_max=1),
        manual=ManualConfig(min_steps=2, max_steps=2, image_size=64),
        part_crop=8,
    )
    run_generate(config, out, progress=False, log=lambda m: None)
    bench = [*("run", "identity", "--data", str(out), "--split", "train"), *TINY_STEPS]
    bench += ["--out", str(out.parent / "run"), "--points-per-part", "5", "--pictures", "0"]
    bench += ["--assembler", ASSEMBLER, "--isolation", "in-process"]
    result = CliRunner().invoke(bench_main, bench)
    assert result.exit_code == 0, result.output
    return out


def _args(cli: str, path: tuple[str, ...], tmp: Path, data: Path) -> list[str]:
    key = (cli, " ".join(path))
    assert key in BASE, f"{cli} {key[1]} has numeric options: give it tiny arguments in BASE"
    return [*path, *(a.format(tmp=tmp, data=data, run=data.parent / "run") for a in BASE[key])]


def assert_runs_or_one_line_error(result) -> None:
    """Exit 0, or exit 2 with exactly one line `Error: …` and no traceback."""
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"traceback: {result.exception!r}\n{result.output}"
    )
    if result.exit_code == 0:
        return
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.output
    assert "Traceback" not in result.output


_RUNS: dict[tuple, object] = {}


def invoke(cli: str, args: list[str]):
    """Run a command line in-process. Lines that parse to the same values (output folders
    aside) run once: `--seed 0` is the default, so it need not render a second time."""
    cmd = CLIS[cli].commands[args[0]]
    try:
        params = cmd.make_context(args[0], list(args[1:])).params
    except click.ClickException:
        return CliRunner().invoke(CLIS[cli], args)  # refused while parsing: no work to save
    key = (cli, args[0], repr(sorted((k, v) for k, v in params.items() if not isinstance(v, Path))))
    if key not in _RUNS:
        _RUNS[key] = CliRunner().invoke(CLIS[cli], args)
    return _RUNS[key]


@pytest.mark.parametrize("cli, command", sorted(BASE))
def test_the_tiny_arguments_run(cli, command, tmp_path, dataset):
    """The control: without the value under test each command runs, so a refusal in the tests
    below is the value's doing."""
    result = invoke(cli, _args(cli, tuple(command.split()), tmp_path, dataset))
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("cli, path, option, value", CASES)
def test_numeric_option_runs_or_is_refused_in_one_line(cli, path, option, value, tmp_path, dataset):
    args = [*_args(cli, path, tmp_path, dataset), option, str(value)]
    assert_runs_or_one_line_error(invoke(cli, args))


# Numbers inside text options: the steps range and the noise model's parameters.
# The noise text is parsed by the same code for both CLIs: the values it accepts run once, in
# `generate`; the benchmark is shown to refuse the bad ones in one line too.
HUGE = str(10**30)
TEXT_CASES = (
    [("legoeca", "generate", "--steps", v) for v in ("-1", "0", "0-2", "-1-2", "2-" + HUGE, HUGE)]
    + [
        ("legoeca", "generate", "--noise", f"gaussian:{key}={v}")
        for key in ("sigma", "copies", "mean")
        for v in ("-1", "0", HUGE, "inf", "nan")
    ]
    + [
        ("legoeca-bench", "run", "--noise", f"gaussian:{v}")
        for v in ("sigma=-1", "sigma=inf", "copies=0", "copies=" + HUGE)
    ]
)


@pytest.mark.parametrize("cli, cmd, option, value", TEXT_CASES)
def test_numbers_in_text_options_run_or_are_refused_in_one_line(
    cli, cmd, option, value, tmp_path, dataset
):
    args = [*_args(cli, (cmd,), tmp_path, dataset), option, value]
    assert_runs_or_one_line_error(invoke(cli, args))
