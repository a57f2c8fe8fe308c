"""The repository stands alone: nothing it holds cites a document or a path outside it, and every
docs/ page it cites exists.

A clone in a folder with nothing beside it must pass every test and leave a reader no dangling
reference. Files are those `git ls-files` lists (the working tree's version of each).
"""

import pathlib
import re
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[1]

# Documents that once lay beside the repository, paths that lead out of it, and the machine's
# work folders. (The pattern is split so this file does not match itself.)
OUTSIDE = re.compile("|".join([
    r"\b(SYSTEM|ESP301|KINEMATICS|SENSOR-AND-FIRMWARE|ESTIMATION)\.md",
    r"\.\./" + r"shared\b", r"\bshared/" + r"(spec|data|seed)\b",
    r"/" + r"work/",
]))
DOCS_CITATION = re.compile(r"(?<![\w./-])(?:\.\./)*docs/([\w./-]+?\.md)\b")


def _tracked():
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    return [ROOT / name for name in out.decode().split("\0") if name]


def _is_recording(path):
    """A recorded run under bags/ (its bag, observations, truth ...), kept unmodified: the paths in
    it say where that run's files were, a fact of the recording, not a citation. Its README is checked."""
    rel = path.relative_to(ROOT)
    return rel.parts[0] == "bags" and len(rel.parts) > 2 and rel.name != "README.md"


def _texts():
    for path in _tracked():
        if not path.is_file() or _is_recording(path):
            continue
        data = path.read_bytes()
        if b"\0" in data:
            continue  # binary
        yield path, data.decode("utf-8", errors="replace")


TEXTS = list(_texts())


def test_the_checks_see_the_repository():
    names = {p.relative_to(ROOT).as_posix() for p, _ in TEXTS}
    assert {"README.md", "docs/contracts.md", "docs/kinematics.md"} <= names
    assert OUTSIDE.search("see " + "KINEMATICS" + ".md") and OUTSIDE.search("/" + "work/main/x")
    assert DOCS_CITATION.search("(docs/esp301.md)").group(1) == "esp301.md"


def test_nothing_cites_a_file_outside_the_repository():
    hits = []
    for path, text in TEXTS:
        for number, line in enumerate(text.splitlines(), 1):
            match = OUTSIDE.search(line)
            if match:
                hits.append(f"{path.relative_to(ROOT)}:{number}: {match.group(0)!r} in {line.strip()[:100]!r}")
    assert not hits, f"{len(hits)} citation(s) of files outside the repository " \
                     f"(cite docs/... instead):\n" + "\n".join(hits)


def _docs_citations():
    for path, text in TEXTS:
        for number, line in enumerate(text.splitlines(), 1):
            for match in DOCS_CITATION.finditer(line):
                yield path, number, match.group(1)
        if path.parent == ROOT / "docs":
            # Links between the pages of docs/ are relative: (kinematics.md).
            for number, line in enumerate(text.splitlines(), 1):
                for match in re.finditer(r"\]\(([\w.-]+\.md)(#[\w-]*)?\)", line):
                    yield path, number, match.group(1)


def test_every_cited_docs_page_exists():
    missing = sorted({f"{path.relative_to(ROOT)}:{number}: docs/{page}"
                      for path, number, page in _docs_citations() if not (ROOT / "docs" / page).is_file()})
    assert not missing, "cited docs pages that do not exist:\n" + "\n".join(missing)


def test_the_two_big_nodes_stay_thin():
    """The sequencer's and the table's ROS nodes stay under 300 lines: what grows belongs in their ROS-free cores."""
    for node in ("src/calib_sequencer/calib_sequencer/node.py", "src/rotary_table/rotary_table/node.py"):
        lines = len((ROOT / node).read_text().splitlines())
        assert lines < 300, f"{node}: {lines} lines"
