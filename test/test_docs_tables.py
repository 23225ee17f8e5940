"""The tables of README.md, docs/*.md and benchmarks/README.md are renderings of the JSON under
benchmarks/results/ (scripts/render_tables.py): a table and its file cannot disagree."""
import json
import os
import shutil
import subprocess
import sys

from conftest import REPO

SCRIPT = os.path.join('scripts', 'render_tables.py')
REDUCED = os.path.join('benchmarks', 'results', 'solve', 'monopod_reduced', 'summary.json')


def render(root, *args):
    proc = subprocess.run([sys.executable, os.path.join(root, SCRIPT), '--root', str(root),
                           *args], capture_output=True, text=True, timeout=60)
    return proc.returncode, proc.stdout + proc.stderr


def checkout_copy(tmp_path):
    """The documents, the results and the script, copied to ``tmp_path``."""
    for rel in ('README.md', 'docs', os.path.join('benchmarks', 'README.md'),
                os.path.join('benchmarks', 'results'), SCRIPT):
        src, dest = os.path.join(REPO, rel), tmp_path / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        (shutil.copytree if os.path.isdir(src) else shutil.copy2)(src, dest)
    return tmp_path


def edit_json(path, change):
    with open(path) as f:
        data = json.load(f)
    change(data)
    with open(path, 'w') as f:
        json.dump(data, f, indent=2)


def test_every_docs_table_matches_its_results_file():
    rc, out = render(REPO, '--check')
    assert rc == 0, out


def test_a_changed_number_in_a_results_file_fails_the_check_naming_the_table(tmp_path):
    root = checkout_copy(tmp_path)

    def slower(d):
        d['solve_time_s'] += 1000.0
    edit_json(root / REDUCED, slower)
    rc, out = render(root, '--check')
    assert rc == 1, out
    assert "README.md: table 'solves' differs" in out and 'monopod_reduced' in out, out
    assert "docs/solver.md" not in out, out       # that table does not show solve_time_s
    readme = (root / 'README.md').read_text()
    rc, out = render(root)                        # re-rendering fixes it ...
    assert rc == 0, out
    assert (root / 'README.md').read_text() != readme
    rc, out = render(root, '--check')             # ... and the check passes again
    assert rc == 0, out


def test_a_missing_key_or_an_unknown_table_is_a_spec_error(tmp_path):
    root = checkout_copy(tmp_path)
    edit_json(root / REDUCED, lambda d: d.pop('torque_cost'))
    rc, out = render(root, '--check')
    assert rc == 2 and "no key 'torque_cost'" in out, out
    shutil.copy2(os.path.join(REPO, REDUCED), root / REDUCED)
    doc = root / 'docs' / 'method.md'
    doc.write_text(doc.read_text() + '\n<!-- table:no_such_table -->\n<!-- /table -->\n')
    rc, out = render(root, '--check')
    assert rc == 2 and "unknown table 'no_such_table'" in out, out


def test_a_table_whose_file_is_not_committed_says_so_instead_of_showing_figures(tmp_path):
    root = checkout_copy(tmp_path)
    os.remove(root / REDUCED)
    rc, out = render(root, '--check')
    assert rc == 1 and "table 'solves'" in out, out
    assert render(root)[0] == 0
    readme = (root / 'README.md').read_text()
    table = readme.split('<!-- table:solves -->')[1].split('<!-- /table -->')[0]
    assert 'Not measured yet' in table and 'monopod_reduced/summary.json' in table
    assert '|' not in table
