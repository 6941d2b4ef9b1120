"""Code fingerprints: comments and docstrings do not count; logic does, transitively,
and only for the modules that import the edited one."""
import shutil
from pathlib import Path

from aina_pipe.engine.fingerprint import CodeFingerprinter, normalised_ast_hash

TOY = Path(__file__).resolve().parents[1] / "toy_project"


def _copy(tmp_path):
    root = tmp_path / "proj"
    shutil.copytree(TOY / "toystages", root / "toystages")
    return root


def _fp(root, module):
    return CodeFingerprinter(root).module_hashes(module)


def test_comments_docstrings_and_layout_do_not_change_the_hash():
    a = 'def f(x):\n    """Doc."""\n    return x + 1\n'
    b = '# a comment\ndef f( x ):\n    # another\n    return (x +\n            1)\n'
    c = 'def f(x):\n    return x + 2\n'
    assert normalised_ast_hash(a) == normalised_ast_hash(b)
    assert normalised_ast_hash(a) != normalised_ast_hash(c)


def test_transitive_closure_follows_project_imports_only(tmp_path):
    root = _copy(tmp_path)
    assert set(_fp(root, "toystages.smooth")) == {"toystages.smooth", "toystages.helpers"}
    assert set(_fp(root, "toystages.lift")) == {"toystages.lift", "toystages.helpers"}  # `from toystages import helpers`
    assert set(_fp(root, "toystages.pool")) == {"toystages.pool"}


def test_helper_edit_changes_only_its_importers(tmp_path):
    root = _copy(tmp_path)
    before = {m: _fp(root, m) for m in ("toystages.smooth", "toystages.lift", "toystages.pool", "toystages.ingest")}
    helper = root / "toystages/helpers.py"
    helper.write_text(helper.read_text().replace('"""Moving average', '"""A moving average') + "\n# note\n")
    assert {m: _fp(root, m) for m in before} == before  # docstring + comment: nothing changes
    helper.write_text(helper.read_text().replace("mean(axis=0)", "sum(axis=0) / window"))
    after = {m: _fp(root, m) for m in before}
    assert after["toystages.smooth"] != before["toystages.smooth"]
    assert after["toystages.lift"] != before["toystages.lift"]
    assert after["toystages.pool"] == before["toystages.pool"]
    assert after["toystages.ingest"] == before["toystages.ingest"]


def test_memo_is_invalidated_by_an_edit(tmp_path):
    root = _copy(tmp_path)
    memo = tmp_path / "memo.json"
    fp = CodeFingerprinter(root, memo)
    first = fp.module_hashes("toystages.pool")
    fp.save()
    assert memo.is_file()
    pool = root / "toystages/pool.py"
    pool.write_text(pool.read_text().replace("sorted(lift)", "sorted(lift, reverse=True)"))
    assert CodeFingerprinter(root, memo).module_hashes("toystages.pool") != first


def test_function_arguments_are_read_from_source(tmp_path):
    root = _copy(tmp_path)
    assert CodeFingerprinter(root).function_args("toystages.smooth", "smooth") == [
        "ingest", "recording", "out", "window", "fail_items", "sleep_s"]


def test_a_stage_visualize_function_does_not_count(tmp_path):
    root = _copy(tmp_path)
    before = _fp(root, "toystages.pool")
    pool = root / "toystages/pool.py"
    pool.write_text(pool.read_text() + "\n\ndef visualize(rec, entry):\n    from toystages import helpers\n    return []\n")
    assert _fp(root, "toystages.pool") == before


def test_every_submodule_named_in_one_import_counts(tmp_path):
    root = tmp_path / "proj"
    (root / "pkg").mkdir(parents=True)
    (root / "pkg" / "__init__.py").write_text("")
    (root / "pkg" / "a.py").write_text("X = 1\n")
    (root / "pkg" / "b.py").write_text("Y = 2\n")
    (root / "pkg" / "c.py").write_text("def f():\n    return 3\n")
    (root / "pkg" / "stage.py").write_text("from pkg import a, b as bb\nfrom .c import f\nimport pkg.a as again\n")
    assert set(_fp(root, "pkg.stage")) == {"pkg.stage", "pkg.a", "pkg.b", "pkg.c"}
    before = _fp(root, "pkg.stage")
    (root / "pkg" / "b.py").write_text("Y = 3\n")
    assert _fp(root, "pkg.stage")["pkg.b"] != before["pkg.b"]
