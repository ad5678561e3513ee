"""The README's and docs/*.md's examples as tests: their fenced blocks, what is done with each,
and running them.

Every fenced block of such a file is one of:

- a shell block (```sh) or a terminal session (```text or ```console whose commands start with
  ``$ ``): run in one temporary folder shared by all blocks, in order, with the ``vpcro`` beside
  ``sys.executable`` first on the PATH and no ``$VPCRO_NETWORK`` (so, as for a user, the default
  network where none is named); each command must succeed, and a session's shown output must be
  what the command prints, line for line (stdout and stderr together);
- a ```python block: a doctest where it has ``>>>`` prompts (output compared, ``...`` and
  whitespace as doctest reads them), else a script that must run;
- a ```json, ```toml or ```xml block: it must parse; a ```text block without ``$ `` is shown
  output.

An HTML comment on the line just before the fence changes that:

- ``<!-- test: skip (WHY) -->``: not run, for the reason given (which is required);
- ``<!-- test: run with ARGS -->``: ``ARGS`` are appended to every ``vpcro`` command of the block
  (a smaller study, say); the shown output is then not compared;
- ``<!-- test: run beside vpcro serve -->``: a ``vpcro serve`` on the default network is started
  first, ``localhost:8000`` stands for it, and each JSON answer must not be an ``error``;
- ``<!-- test: file NAME -->``: the block is written to ``NAME`` in the folder, for later blocks.

Any other block (another language, a fence without one, an unknown comment) is refused, so that a
new example is never silently untested.
"""

from __future__ import annotations

import doctest
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
import urllib.request
import xml.etree.ElementTree as ElementTree
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[^\s`]*)[ \t]*$")
DIRECTIVE = re.compile(r"^[ \t]*<!--[ \t]*test:(?P<what>.*?)-->[ \t]*$")
#: Environment variables that would make a command route elsewhere than a user's would.
CLEARED_ENV = ("VPCRO_NETWORK", "VPCRO_API_KEY", "VPCRO_SERVE_CONFIG")
COMMAND_TIMEOUT_S = 120


class PlanError(ValueError):
    """A block the tests do not know how to check (the message names its line)."""


@dataclass(frozen=True)
class Block:
    """One fenced block: its fence's line (1-based), language, text and test comment."""

    line: int
    lang: str
    text: str
    directive: str | None


@dataclass(frozen=True)
class Step:
    """What the test does with a block: ``kind`` is one of skip, file, json, toml, shown,
    shell, session, doctest, script; ``arg`` the skip reason, file name or extra arguments."""

    block: Block
    kind: str
    arg: str = ""
    server: bool = False


def blocks(markdown: str) -> list[Block]:
    """The fenced blocks of a Markdown text, in order (indented fences too, as in lists)."""
    lines = markdown.splitlines()
    found: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent = m["indent"]
        end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
        if end is None:
            raise PlanError(f"line {i + 1}: a ``` block that is never closed")
        body = [s[len(indent):] if s.startswith(indent) else s.lstrip() for s in lines[i + 1:end]]
        d = DIRECTIVE.match(lines[i - 1]) if i else None
        found.append(Block(i + 1, m["lang"], "\n".join(body) + "\n",
                           d["what"].strip() if d else None))
        i = end + 1
    return found


def is_session(block: Block) -> bool:
    return any(s.startswith("$ ") for s in block.text.splitlines())


def plan(block: Block) -> Step:
    """What to do with ``block``; raises PlanError for a block neither run nor skipped."""
    where = f"line {block.line}"
    runnable = block.lang in ("sh", "python") or (block.lang in ("text", "console")
                                                   and is_session(block))
    d = block.directive
    if d is not None:
        if m := re.fullmatch(r"skip \((.*\S.*)\)", d):
            return Step(block, "skip", m[1].strip())
        if m := re.fullmatch(r"file (\S+)", d):
            return Step(block, "file", m[1])
        shell_kind = "session" if is_session(block) else "shell"
        if m := re.fullmatch(r"run with (\S.*)", d):
            if block.lang not in ("sh", "text", "console") or not runnable:
                raise PlanError(f"{where}: 'run with' applies to shell blocks and sessions")
            return Step(block, shell_kind, m[1].strip())
        if d == "run beside vpcro serve":
            if block.lang != "sh":
                raise PlanError(f"{where}: 'run beside vpcro serve' applies to ```sh blocks")
            return Step(block, "shell", server=True)
        raise PlanError(f"{where}: unknown test comment {d!r} (skip (WHY), run with ARGS, "
                        "run beside vpcro serve, file NAME)")
    if block.lang in ("json", "toml", "xml"):
        return Step(block, block.lang)
    if block.lang == "sh":
        return Step(block, "shell")
    if block.lang in ("text", "console") and is_session(block):
        return Step(block, "session")
    if block.lang == "text":
        return Step(block, "shown")
    if block.lang == "python":
        return Step(block, "doctest" if ">>>" in block.text else "script")
    lang = f"```{block.lang}" if block.lang else "a ``` block without a language"
    raise PlanError(f"{where}: no way to run {lang}: run it as sh, text with '$ ' or python, "
                    "or mark it <!-- test: skip (why) -->")


def sessions(text: str) -> list[tuple[str, list[str]]]:
    """A terminal session's commands (after ``$ ``) with the lines shown after each."""
    out: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        if line.startswith("$ "):
            out.append((line[2:], []))
        elif out:
            out[-1][1].append(line.rstrip())
        elif line.strip():
            raise PlanError(f"output before the first command: {line!r}")
    for _, shown in out:
        while shown and not shown[-1]:
            shown.pop()
    return out


def json_documents(text: str) -> list[object]:
    """The JSON documents printed one after another in ``text``."""
    decoder, docs, i = json.JSONDecoder(), [], 0
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i == len(text):
            return docs
        doc, i = decoder.raw_decode(text, i)
        docs.append(doc)


class Runner:
    """Runs the steps of one Markdown file (``name``) in one folder; ``failures`` holds what
    went wrong."""

    def __init__(self, folder: Path, inputs: dict[str, Path], name: str = "README.md"):
        self.folder, self.name = folder, name
        for name, source in inputs.items():  # the files the examples name, as in a clone
            target = folder / name
            if source.is_dir():
                shutil.copytree(source, target)
            else:
                shutil.copyfile(source, target)
        bindir = str(Path(sys.executable).parent)
        self.env = {k: v for k, v in os.environ.items() if k not in CLEARED_ENV}
        self.env["PATH"] = bindir + os.pathsep + self.env.get("PATH", "")
        self.failures: list[str] = []
        self.compared = 0
        self._server: subprocess.Popen | None = None
        self._port = 0

    def close(self) -> None:
        if self._server is not None:
            self._server.terminate()
            try:
                self._server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._server.kill()
                self._server.wait()

    def fail(self, step: Step, message: str) -> None:
        self.failures.append(f"{self.name} line {step.block.line} ({step.block.lang}): {message}")

    def run(self, step: Step) -> None:
        getattr(self, f"_{step.kind}")(step)

    # -- the kinds of step ------------------------------------------------------------------

    def _skip(self, step: Step) -> None:
        pass

    def _shown(self, step: Step) -> None:
        pass

    def _file(self, step: Step) -> None:
        (self.folder / step.arg).write_text(step.block.text, encoding="utf-8")

    def _json(self, step: Step) -> None:
        try:
            json.loads(step.block.text)
        except ValueError as exc:
            self.fail(step, f"not JSON: {exc}")

    def _xml(self, step: Step) -> None:
        try:
            ElementTree.fromstring(step.block.text)
        except ElementTree.ParseError as exc:
            self.fail(step, f"not XML: {exc}")

    def _toml(self, step: Step) -> None:
        try:
            tomllib.loads(step.block.text)
        except ValueError as exc:
            self.fail(step, f"not TOML: {exc}")

    def _shell(self, step: Step) -> None:
        script = step.block.text
        if step.server:
            script = script.replace("localhost:8000", f"127.0.0.1:{self.server_port()}")
        code, out = self.bash(script, step.arg)
        if code:
            self.fail(step, f"exit status {code}:\n{out}")
        elif step.server:
            try:
                docs = json_documents(out)
            except ValueError as exc:
                self.fail(step, f"an answer that is not JSON ({exc}):\n{out}")
                return
            bad = [d for d in docs if isinstance(d, dict) and "error" in d]
            if not docs or bad:
                self.fail(step, f"the service answered {bad or 'nothing'}")

    def _session(self, step: Step) -> None:
        for command, shown in sessions(step.block.text):
            code, out = self.bash(command, step.arg)
            printed = [s.rstrip() for s in out.splitlines()]
            while printed and not printed[-1]:
                printed.pop()
            if code:
                self.fail(step, f"$ {command}: exit status {code}:\n{out}")
            elif not step.arg:
                self.compared += 1
                if printed != shown:
                    self.fail(step, f"$ {command} printed other lines than shown:\n"
                              + "\n".join(_diff(shown, printed)))

    def _doctest(self, step: Step) -> None:
        test = doctest.DocTestParser().get_doctest(step.block.text, {},
                                                   f"{self.name}:{step.block.line}", self.name,
                                                   step.block.line)
        report: list[str] = []
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        with self.as_user():
            result = runner.run(test, out=report.append)
        self.compared += result.attempted
        if result.failed:
            self.fail(step, "".join(report))

    def _script(self, step: Step) -> None:
        code, out = _run([sys.executable, "-"], self.folder, self.env, stdin=step.block.text)
        if code:
            self.fail(step, f"exit status {code}:\n{out}")

    # -- helpers ----------------------------------------------------------------------------

    def bash(self, script: str, extra_args: str = "") -> tuple[int, str]:
        """Run ``script`` in the folder; (exit status, stdout and stderr as printed)."""
        prelude = "set -euo pipefail\n"
        if extra_args:
            prelude += f'vpcro() {{ command vpcro "$@" {extra_args}; }}\n'
        return _run(["bash", "-c", prelude + script], self.folder, self.env)

    @contextmanager
    def as_user(self) -> Iterator[None]:
        """This process in the folder with the commands' environment, for in-process doctests."""
        saved_env, saved_cwd = dict(os.environ), os.getcwd()
        os.environ.clear()
        os.environ.update(self.env)
        os.chdir(self.folder)
        try:
            yield
        finally:
            os.chdir(saved_cwd)
            os.environ.clear()
            os.environ.update(saved_env)

    def server_port(self) -> int:
        """The port of a ``vpcro serve`` on the default network, started on first use."""
        if self._server is None:
            from servers import free_port

            self._port = free_port()
            self._server = subprocess.Popen(["vpcro", "serve", "--port", str(self._port)],
                                            cwd=self.folder, env=self.env,
                                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                            text=True)
            deadline = time.monotonic() + 60
            while True:
                if self._server.poll() is not None:
                    raise RuntimeError(f"vpcro serve exited: {self._server.stderr.read()}")
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{self._port}/healthz",
                                                timeout=5):
                        break
                except OSError:
                    if time.monotonic() > deadline:
                        raise RuntimeError("vpcro serve did not answer /healthz in 60 s")
                    time.sleep(0.2)
        return self._port


def _run(argv: list[str], cwd: Path, env: dict[str, str], stdin: str | None = None
         ) -> tuple[int, str]:
    """(exit status, stdout and stderr as printed) of ``argv``; on a timeout the command and
    every process it started are killed (a study's workers too), and the status is -9."""
    proc = subprocess.Popen(argv, cwd=cwd, env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(stdin, timeout=COMMAND_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return -9, f"{out}\n(killed after {COMMAND_TIMEOUT_S} s)"
    return proc.returncode, out


def _diff(shown: list[str], printed: list[str]) -> list[str]:
    import difflib

    return list(difflib.unified_diff(shown, printed, "shown", "printed",
                                     lineterm=""))
