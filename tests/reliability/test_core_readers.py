"""Items 11 and 13 of issue 15: rollout logs, config files and CLI paths fail clearly."""

from __future__ import annotations

import io
import json
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from progress_monitor import ConfigError, MonitorConfig, ProgressMonitor
from progress_monitor.cli import main
from progress_monitor.offline import LogFormatError, iter_episodes

HEADER = json.dumps({"type": "header", "format": "progress-monitor/rollout", "version": 1})


def _query(i: int, answer: str = "The number of subtasks is 2.") -> str:
    return json.dumps({"type": "query", "episode": "ep", "query": i, "answer": answer, "task": "t"})


END = json.dumps({"type": "episode", "episode": "ep", "success": True, "length": 9})


def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


BAD_LINES = {
    "deeply nested": ("[" * 100_000 + "]" * 100_000).encode(),
    "huge integer": ('{"type": "query", "episode": "ep", "query": ' + "9" * 5000 + "}").encode(),
    "invalid UTF-8": b'{"type": "query", "episode": "ep", "query": 1, "answer": "\xff"}',
    "not JSON": b"{not json",
}


@pytest.mark.parametrize("name", BAD_LINES)
def test_item11_a_bad_line_is_skipped_counted_and_the_rest_read(tmp_path: Path, name: str) -> None:
    path = tmp_path / "log.jsonl"
    lines = [HEADER.encode(), _query(0).encode(), BAD_LINES[name], _query(2).encode(), END.encode()]
    path.write_bytes(b"\n".join(lines) + b"\n")
    errors: list[LogFormatError] = []
    (episode,) = iter_episodes([path], on_error=errors.append)
    assert [q.query for q in episode.queries] == [0, 2] and episode.success is True
    assert [(e.path, e.line) for e in errors] == [(str(path), 3)]
    code, out, err = cli("replay", str(path))
    assert code == 0 and "| paper | 1 |" in out and "1 bad record(s) skipped" in err
    assert cli("replay", str(path), "--strict", "--quiet")[0] == 1


def test_item11_an_answer_with_u001c_does_not_abort_replay(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    answer = "the action that the robot should take is [[1,\x1c2]]"
    path.write_text("\n".join([HEADER, _query(0, answer), _query(1, answer), END]) + "\n")
    assert cli("replay", str(path), "--quiet")[0] == 0
    assert cli("calibrate", str(path), "--alpha", "0.5", "--quiet")[0] in (0, 3)


def test_item11_a_non_json_file_is_not_an_episode(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# A title\n\nSome text.\n")
    errors: list[LogFormatError] = []
    assert list(iter_episodes([readme], on_error=errors.append)) == []
    assert [str(e) for e in errors] == [
        f"{readme}:1: not a log: the first line is neither a JSON object nor an array"
    ]
    code, _, err = cli("replay", str(readme), "--quiet")
    assert code == 1 and f"progress-monitor: error: no episode found in {readme}" in err
    broken = tmp_path / "broken.json"
    broken.write_text('{\n  "frames": [1, 2\n')  # a pretty-printed object, cut short
    assert list(iter_episodes([broken], on_error=errors.append)) == []
    assert errors[-1].detail.startswith("not valid JSON (the whole file) at column")


def test_item11_a_v2_header_is_refused_not_used(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    v2 = json.dumps({"type": "header", "format": "progress-monitor/rollout", "version": 2})
    path.write_text("\n".join([v2, _query(0), END]) + "\n")
    errors: list[LogFormatError] = []
    assert list(iter_episodes([path], on_error=errors.append)) == []
    assert len(errors) == 1 and "unsupported header" in errors[0].detail
    assert "the rest of the file is not read" in errors[0].detail
    assert cli("replay", str(path), "--quiet")[0] == 1


CONFIG_ERRORS = [
    ('{"count": {"window": 1}}', "count.window: Input should be greater than or equal to 2, actual value: 1"),
    ('{"count": {"window": "x"}}', "count.window: Input should be a valid integer"),
    ('{"bogus": 1}', "bogus: Extra inputs are not permitted, actual value: 1"),
    (
        '{"rewind": {"instruction": "   "}}',
        "rewind.instruction: Value error, must not be blank, actual value: '   '",
    ),
    ('{"count": ', "path: the config file is not valid JSON at line 1 column 11: Expecting value"),
    ("[1, 2]", "path: the config file must hold a JSON object, actual type: list"),
    (
        '{"count": {"window": ' + "9" * 5000 + "}}",
        "path: the config file is not valid JSON: Exceeds the limit",
    ),
]


@pytest.mark.parametrize(("text", "message"), CONFIG_ERRORS)
def test_item13_config_file_errors_name_the_field_and_value_once(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "cfg.json"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        MonitorConfig.from_file(path)
    assert str(info.value).startswith(message)
    assert str(info.value).count("actual value:") == 1 and not str(info.value).startswith("config:")


def test_item13_bad_utf8_in_a_config_file_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "cfg.json"
    path.write_bytes(b'{"rewind": {"instruction": "\xff"}}')
    message = f"path: the config file is not valid UTF-8 (byte 28: b'\\xff'), actual value: {str(path)!r}"
    with pytest.raises(ConfigError, match=re.escape(message)):
        MonitorConfig.from_file(path)


@pytest.mark.parametrize(
    "build",
    [
        lambda d: MonitorConfig(**d),
        MonitorConfig.model_validate,
        lambda d: MonitorConfig.model_validate_json(json.dumps(d)),
    ],
    ids=["init", "model_validate", "model_validate_json"],
)
def test_item13_nested_errors_are_reported_once_by_every_constructor(build: Callable[[dict], object]) -> None:
    with pytest.raises(ConfigError) as info:
        build({"count": {"window": 1}})
    assert (info.value.field, info.value.value) == ("count.window", 1)


def test_item13_a_blank_rewind_instruction_is_refused_by_the_config() -> None:
    with pytest.raises(ConfigError, match=re.escape("rewind.instruction: Value error, must not be blank")):
        MonitorConfig(rewind={"instruction": " \t"})
    ProgressMonitor(MonitorConfig(rewind={"instruction": "back off"}))  # what passes the config builds


@pytest.fixture
def log(tmp_path: Path) -> Path:
    path = tmp_path / "log.jsonl"
    path.write_text("\n".join([HEADER, _query(0), _query(1), END]) + "\n")
    return path


def test_item13_cli_paths_give_clear_errors(tmp_path: Path, log: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_bytes(b"\xff\xfe")
    cases = [
        (("replay", str(log), "-c", str(bad)), 2, "progress-monitor: error: bad config"),
        (("calibrate", str(log), "--alpha", "0.2", "--base", str(bad)), 2, "not valid UTF-8"),
        (("replay", str(log), "--labels", str(bad)), 2, f"{bad}: labels file is not valid UTF-8 (byte 0)"),
        (("replay", str(log), "--json", str(tmp_path / "no" / "m.json")), 2, "--json: the folder"),
        (("calibrate", str(log), "--alpha", "0.2", "--out", str(tmp_path)), 2, "--out must name a file"),
        (("replay", str(log), "--plot", str(tmp_path / "x.txt")), 2, "--plot must name a .png file"),
    ]
    for argv, code, message in cases:
        got, _, err = cli(*argv, "--quiet")
        assert (got, message in err, "Traceback" in err) == (code, True, False), (argv, err)
    assert not (tmp_path / "x.txt").exists()


def test_item13_replay_of_an_unsearchable_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def denied(self: Path, pattern: str) -> object:
        raise PermissionError(13, "Permission denied", "/proc/1/cwd")

    monkeypatch.setattr(Path, "rglob", denied)
    code, _, err = cli("replay", str(tmp_path), "--quiet")
    assert code == 2
    assert "progress-monitor: error: cannot search the logs: Permission denied: '/proc/1/cwd'" in err
