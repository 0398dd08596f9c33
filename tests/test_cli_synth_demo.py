"""``ocular demo`` and ``ocular synth``: their user errors (one ``ocular: ...`` line, exit 2), help and output.

The session is cut to a few frames where a bag is written (the layout, not the rendering, is under test here;
tests/test_cli_replay.py writes and replays a whole one)."""

from __future__ import annotations

from pathlib import Path

import pytest

import ocular_skill.cli as cli
import ocular_skill.sim.session as sim_session


@pytest.fixture(autouse=True)
def _only_demo_and_synth(monkeypatch):
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("demo", "synth"))


def run(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def short_sessions(monkeypatch):
    """generate_session, its sessions cut to their first 3 frames."""
    real = sim_session.generate_session

    def short(*args, **kwargs):
        session = real(*args, **kwargs)
        session.n_frames = 3
        return session

    monkeypatch.setattr(sim_session, "generate_session", short)


@pytest.mark.parametrize(("views", "words"), [
    ("0", "learning.views must be a finite number in [1, 1000], got 0"),
    ("-2", "learning.views must be a finite number in [1, 1000], got -2"),
    ("1001", "learning.views must be a finite number in [1, 1000], got 1001"),
    ("35", "35 views 1 s apart take 34 s, not less than timeout 30 s"),  # the default learning.timeout
])
def test_demo_views_the_learning_section_refuses_are_user_errors(capsys, views, words):
    code, out, err = run(capsys, "demo", "--views", views, "--quiet")
    assert code == 2 and out == ""
    assert err.startswith(f"ocular: --views {views}: ") and words in err and err.count("\n") == 1


def test_demo_views_within_a_configured_timeout_pass_the_check(capsys, monkeypatch, tmp_path):
    """35 views need a learning.timeout over 34 s: with one from --config the demo goes on to the session."""
    def stop(**kwargs):
        raise ValueError(f"stopped at the session with views={kwargs['views']}")

    monkeypatch.setattr(sim_session, "generate_session", stop)
    config = tmp_path / "c.yaml"
    config.write_text("learning: {timeout: 60}\n")
    code, _, err = run(capsys, "demo", "--views", "35", "--config", config, "--quiet")
    assert code == 2 and err == "ocular: cannot generate the session: stopped at the session with views=35\n"


def test_synth_refuses_a_missing_output_directory(capsys, tmp_path):
    out = tmp_path / "missing" / "x.mcap"
    code, stdout, err = run(capsys, "synth", out, "--objects", "1", "--views", "1", "--compression", "none")
    assert code == 2 and stdout == ""
    assert err == f"ocular: output directory does not exist: {out.parent}\n"
    assert not out.parent.exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc (no directory can be made there)")
def test_synth_bag_that_cannot_be_created_is_a_user_error(capsys, short_sessions):
    code, _, err = run(capsys, "synth", "/proc/ocular-test.mcap", "--compression", "none")
    assert code == 2 and err.startswith("ocular: /proc/ocular-test.mcap: cannot create bag: ")
    assert err.count("\n") == 1


def test_synth_says_what_it_wrote(capsys, tmp_path, short_sessions):
    """The bag is rosbag2's directory layout (what replay, play and ros2 bag read): the message names both."""
    out = tmp_path / "s.mcap"
    code, stdout, err = run(capsys, "synth", out, "--objects", "1", "--views", "1")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "s.mcap.mcap"]
    assert f"to the bag directory {out}: metadata.yaml, s.mcap.mcap." in stdout
    assert "Wrote 3 frames" in stdout


def test_synth_help_gives_the_measured_compression(capsys):
    with pytest.raises(SystemExit):
        cli.main(["synth", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "about 3x" not in text  # zstd on the rendered noise: 3016 -> 2109 MB (ocular_skill.bag.writer.BagWriter)
    assert "1.43x smaller" in text and "2109 instead of 3016 MB" in text
    assert "metadata.yaml" in text and "parent directory must exist" in text


def test_an_interrupted_synth_leaves_no_bag(capsys, tmp_path, monkeypatch):
    """Ctrl-C while rendering: the writer closes the bag on the way out, a valid bag of the first frames that
    replay would read as a whole session; synth removes its unfinished output and says so (exit 130)."""
    real = sim_session.generate_session

    def interrupted(*args, **kwargs):
        session = real(*args, **kwargs)
        frames = session.frames

        def first_two_then_ctrl_c():
            for i, frame in enumerate(frames()):
                if i == 2:
                    raise KeyboardInterrupt
                yield frame

        session.frames = first_two_then_ctrl_c
        return session

    monkeypatch.setattr(sim_session, "generate_session", interrupted)
    out = tmp_path / "s.mcap"
    code, _, err = run(capsys, "synth", out, "--objects", "1", "--views", "1", "--compression", "none")
    assert code == 130
    assert err == f"ocular: interrupted: removed the unfinished bag {out}\n"
    assert not out.exists() and list(tmp_path.iterdir()) == []
