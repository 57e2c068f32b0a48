"""``cell keys``: a real key directory on disk (CA, certificates, passwords, ACL, modes)."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from controller.cli.main import main
from controller.security.keys import BUILTIN, KeyDir, KeyDirError


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_init_writes_a_ca_and_one_certificate_per_identity(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    root = tmp_path / "K"
    assert main(["keys", "init", str(root), "--cell", "pih_single_arm"]) == 0
    assert "pih_single_arm" in capsys.readouterr().out
    kd = KeyDir(root)
    assert kd.cell == "pih_single_arm" and kd.identities == BUILTIN
    ca = x509.load_pem_x509_certificate((root / "ca.pem").read_bytes())
    for name in BUILTIN:
        cert = x509.load_pem_x509_certificate((root / f"{name}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        cert.verify_directly_issued_by(ca)
        assert _mode(root / f"{name}.key") == 0o600 and _mode(root / f"{name}.password") == 0o600
    assert _mode(root / "ca.key") == 0o600 and _mode(root / "passwords.txt") == 0o600
    assert _mode(root) == 0o700
    users = dict(line.split(":", 1) for line in (root / "passwords.txt").read_text().split())
    assert set(users) == set(BUILTIN) and len(set(users.values())) == len(BUILTIN)
    acl = json.loads((root / "acl.json5").read_text())
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == {f"id:{n}" for n in BUILTIN}
    # subjects are certificate common names, never Zenoh ids
    assert all(set(s) == {"id", "cert_common_names"} for s in acl["subjects"])
    assert any("petricell/v1/pih_single_arm/hw/**" in r["key_exprs"] for r in acl["rules"])


def test_init_refuses_to_overwrite_keys(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["keys", "init", str(tmp_path / "K")]) == 0
    before = (tmp_path / "K" / "ca.key").read_bytes()
    assert main(["keys", "init", str(tmp_path / "K")]) == 2
    err = capsys.readouterr().err.strip()
    assert "already holds keys" in err and "\n" not in err
    assert (tmp_path / "K" / "ca.key").read_bytes() == before


def test_add_operator_issues_a_person_and_widens_the_acl(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    root = tmp_path / "K"
    KeyDir(root).init(None)
    assert main(["keys", "add-operator", "alice", "--role", "engineer", "--keys", str(root)]) == 0
    assert "restart" in capsys.readouterr().out
    kd = KeyDir(root)
    assert kd.role("alice") == "engineer" and _mode(root / "alice.key") == 0o600
    acl = json.loads((root / "acl.json5").read_text())
    keys = [k for r in acl["rules"] if r["id"] == "command:alice" for k in r["key_exprs"]]
    assert sorted(keys) == ["petricell/v1/*/ctl/cmd/engineer/alice",
                            "petricell/v1/*/ctl/cmd/operator/alice"]
    assert "alice:" in (root / "passwords.txt").read_text()
    assert main(["keys", "add-operator", "alice", "--role", "viewer", "--keys", str(root)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["keys", "revoke", "bob", "--keys", str(root)]) == 2
    assert main(["keys", "revoke", "alice", "--keys", str(root)]) == 0
    assert "alice" not in KeyDir(root).identities and not (root / "alice.key").exists()
    assert "alice" not in (root / "acl.json5").read_text()


@pytest.mark.parametrize("args, error", [
    (["add-operator", "bad/name", "--role", "operator"], "forbidden character"),
    (["add-operator", "bob", "--role", "driver"], "--role"),
    (["add-operator", "bob", "--role", "operator", "--keys", "/nonexistent"], "not a key directory"),
    (["init", "X", "--cell", "a*b"], "forbidden character"),
])
def test_bad_input_is_one_line(tmp_path: Path, capsys, args: list[str], error: str) -> None:  # type: ignore[no-untyped-def]
    KeyDir(tmp_path / "K").init(None)
    if "--keys" not in args and args[0] != "init":
        args = [*args, "--keys", str(tmp_path / "K")]
    if args[0] == "init":
        args = ["init", str(tmp_path / "X"), *args[2:]]
    assert main(["keys", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert error in err and "\n" not in err and "Traceback" not in err


def test_revoking_a_builtin_identity_is_refused(tmp_path: Path) -> None:
    kd = KeyDir(tmp_path / "K")
    kd.init(None)
    with pytest.raises(KeyDirError, match="built-in"):
        kd.revoke("driver")
