"""protocol/generate.py and make_docs.py: regenerate only on change, one-line errors, docs in step, C compiles."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
XML = REPO / "protocol" / "tdcr.xml"
GENERATE = REPO / "protocol" / "generate.py"


def generate(*args):
    return subprocess.run([sys.executable, str(GENERATE), *map(str, args)], capture_output=True, text=True, cwd=REPO)


def snapshot(folder):
    """Every file under folder with its mtime and bytes."""
    return {p.relative_to(folder): (p.stat().st_mtime_ns, p.read_bytes()) for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A private output folder generated once from a copy of the XML (tests may edit the copy)."""
    tmp = tmp_path_factory.mktemp("gen")
    xml = tmp / "tdcr.xml"
    shutil.copyfile(XML, xml)
    result = generate("--out", tmp / "out", "--xml", xml)
    assert result.returncode == 0, result.stderr
    return tmp / "out", xml


def test_outputs_are_where_the_firmware_and_host_look(built):
    out, _ = built
    for rel in ("c/tdcr/mavlink.h", "c/tdcr_dialect.h", "c/tdcr_vectors.h", "c/common/common.h",
                "python/tdcr.py", "xml/common.xml", "xml/standard.xml", "xml/minimal.xml", "xml/tdcr.xml"):
        assert (out / rel).is_file(), rel
    assert "#define MAVLINK_VERSION" in (out / "c" / "tdcr" / "version.h").read_text()
    assert (out / "c" / "mavlink_sha256.h").is_file()  # only the MAVLink 2 headers ship it


def test_second_run_writes_nothing(built):
    out, xml = built
    before = snapshot(out)
    result = generate("--out", out, "--xml", xml)
    assert result.returncode == 0 and "up to date" in result.stdout
    assert snapshot(out) == before
    assert generate("--out", out, "--xml", xml, "--check").returncode == 0


def test_a_changed_description_rewrites_only_the_files_it_touches(built):
    out, xml = built
    before = snapshot(out)
    text = xml.read_text()
    xml.write_text(text.replace("Sequence number, incremented", "Sequence number (edited), incremented"))
    try:
        assert generate("--out", out, "--xml", xml, "--check").returncode == 3
        assert generate("--out", out, "--xml", xml).returncode == 0
        after = snapshot(out)
        changed = {str(rel) for rel in after if after[rel] != before.get(rel)}
        assert "c/tdcr/mavlink_msg_tdcr_cable_setpoint.h" in changed
        assert not any(c.startswith("c/common/") for c in changed)  # untouched headers keep their mtime
        header = lambda snap: snap[Path("c/tdcr_dialect.h")][1]  # noqa: E731
        assert header(after) == header(before)  # descriptions are not part of the hash
    finally:
        xml.write_text(text)
        assert generate("--out", out, "--xml", xml).returncode == 0


def test_a_changed_enum_value_changes_the_hash(built, tmp_path):
    out, xml = built
    bad = tmp_path / "tdcr.xml"
    bad.write_text(xml.read_text().replace('value="4" name="TDCR_RESET_CAUSE_PIN"', 'value="6" name="TDCR_RESET_CAUSE_PIN"'))
    assert generate("--out", tmp_path / "out", "--xml", bad).returncode == 0
    assert (tmp_path / "out" / "c" / "tdcr_dialect.h").read_text() != (out / "c" / "tdcr_dialect.h").read_text()


BROKEN = [
    ("syntax", lambda s: s.replace("</messages>", ""), "XML syntax error"),
    ("id outside block", lambda s: s.replace('id="31101"', 'id="500"'), "id 500 is outside the tdcr block"),
    ("duplicate id", lambda s: s.replace('id="31101"', 'id="31100"'), "Duplicate message id 31100"),
    ("unknown type", lambda s: s.replace('type="uint32_t" name="seq"', 'type="uint33_t" name="seq"'), "uint33_t"),
    ("unknown unit", lambda s: s.replace('units="c%"', 'units="percent"'), "not a MAVLink unit"),
    ("command outside block", lambda s: s.replace('value="31102" name="MAV_CMD_TDCR_ESTOP"', 'value="31010" name="MAV_CMD_TDCR_ESTOP"'),
     "outside the tdcr command block"),
    ("bitmask not a bit", lambda s: s.replace('value="64" name="TDCR_FAULT_OVERCURRENT"', 'value="65" name="TDCR_FAULT_OVERCURRENT"'),
     "is not a single bit"),
    ("message prefix", lambda s: s.replace('name="TDCR_CABLE_STATE"', 'name="CABLE_STATE"'), "must be named TDCR_"),
    ("missing description", lambda s: s.replace("<description>Flags of TDCR_CABLE_SETPOINT.</description>", ""),
     "TDCR_SETPOINT_FLAGS: no description"),
]


@pytest.mark.parametrize("mutate,problem", [b[1:] for b in BROKEN], ids=[b[0] for b in BROKEN])
def test_an_invalid_xml_fails_with_one_line_naming_file_and_problem(tmp_path, mutate, problem):
    bad = tmp_path / "bad.xml"
    bad.write_text(mutate(XML.read_text()))
    result = generate("--out", tmp_path / "out", "--xml", bad)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and problem in lines[0], result.stderr
    assert not (tmp_path / "out" / "c").exists() and not (tmp_path / "out" / ".stamp").exists()


def test_an_invalid_xml_leaves_the_previous_outputs_alone(built, tmp_path):
    out, xml = built
    before = snapshot(out)
    bad = tmp_path / "tdcr.xml"
    bad.write_text(xml.read_text().replace('id="31101"', 'id="500"'))
    assert generate("--out", out, "--xml", bad).returncode == 1
    assert snapshot(out) == before


def test_docs_are_up_to_date_with_the_xml():
    result = subprocess.run([sys.executable, str(REPO / "protocol" / "make_docs.py"), "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr + " (run: python protocol/make_docs.py)"


def test_docs_check_notices_a_change(tmp_path):
    doc = tmp_path / "protocol.md"
    doc.write_text((REPO / "docs" / "protocol.md").read_text().replace("Target cable lengths", "Old text"))
    cmd = [sys.executable, str(REPO / "protocol" / "make_docs.py"), "--doc", str(doc)]
    assert subprocess.run(cmd + ["--check"], capture_output=True).returncode == 1
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    assert doc.read_text() == (REPO / "docs" / "protocol.md").read_text()  # hand-written parts kept


def test_generated_c_compiles_warning_free_with_the_firmware_flags(built, tmp_path):
    assert shutil.which("gcc"), "gcc is needed to compile the generated C (apt-get install -y gcc)"
    out, _ = built
    src = tmp_path / "use.c"
    src.write_text('#include "tdcr/mavlink.h"\n#include "tdcr_dialect.h"\n#include "tdcr_vectors.h"\n'
                   '#include "tdcr_rx.h"\n'
                   "int main(void) {\n  tdcr_rx_t rx; mavlink_message_t m; unsigned n = 0;\n  tdcr_rx_init(&rx);\n"
                   "  for (unsigned i = 0; i < TDCR_VECTOR_COUNT; i++)\n"
                   "    for (unsigned k = 0; k < tdcr_vectors[i].frame_len; k++) {\n"
                   "      tdcr_rx_push(&rx, tdcr_vectors[i].frame[k]);\n      while (tdcr_rx_next(&rx, &m)) n++;\n    }\n"
                   "  return n == TDCR_VECTOR_COUNT && TDCR_STREAM_COUNT > 0 && TDCR_DIALECT_HASH != 0u ? 0 : 1;\n}\n")
    exe = tmp_path / "use"
    # our code (and tdcr_rx.h) with -Werror and extra warnings; the generated headers via -isystem
    cc = subprocess.run(["gcc", "-std=c11", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wshadow",
                         "-isystem", str(out / "c"), "-I", str(REPO / "protocol" / "c"), str(src), "-o", str(exe)],
                        capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    assert subprocess.run([str(exe)]).returncode == 0

