"""The render stage on a Dask cluster secured with mutual TLS: certificates made here, loopback."""

import datetime
import ipaddress

import pytest

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")
x509 = pytest.importorskip("cryptography.x509", reason="cryptography is not installed")

import dask  # noqa: E402
from cryptography.hazmat.primitives import hashes, serialization  # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ec  # noqa: E402
from cryptography.x509.oid import NameOID  # noqa: E402

from pipeline import DatasetError, Rig  # noqa: E402
from pipeline.config import DataSpec  # noqa: E402
from pipeline.data.build import render_split  # noqa: E402
from pipeline.data.cluster import insecure_scheduler  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.synthetic import write_dataset  # noqa: E402


def _cert(subject, issuer_name, key, issuer_key, ca: bool):
    now = datetime.datetime.now(datetime.timezone.utc)
    b = (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer_name).public_key(key.public_key())
         .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
         .not_valid_after(now + datetime.timedelta(days=1))
         .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if not ca:
        b = b.add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                         x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                            critical=False)
    return b.sign(issuer_key, hashes.SHA256())


def make_pki(d):
    """A CA and one certificate it signed (for scheduler, workers and client): their PEM files."""
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "more-data test CA")])
    ca = _cert(ca_name, ca_name, ca_key, ca_key, ca=True)
    leaf = _cert(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")]), ca_name, key, ca_key, ca=False)
    files = {"ca": d / "ca.pem", "cert": d / "node.pem", "key": d / "node-key.pem"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(leaf.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()))
    return {k: str(v) for k, v in files.items()}


def files(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_a_tls_build_equals_a_local_one_and_a_client_without_a_certificate_is_refused(tmp_path):
    from distributed.security import Security

    pki = make_pki(tmp_path)
    sec = Security(tls_ca_file=pki["ca"], tls_scheduler_cert=pki["cert"], tls_scheduler_key=pki["key"],
                   tls_worker_cert=pki["cert"], tls_worker_key=pki["key"], tls_client_cert=pki["cert"],
                   tls_client_key=pki["key"], require_encryption=True)
    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 2}, classes=["bed", "chair"])
    classes, entries = scan(root, "test")
    s = DataSpec(rig=Rig(image_size=48), shard_size=3)
    local = render_split(root, entries, classes, tmp_path / "local", "test", s, jobs=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  protocol="tls://", security=sec, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://") and insecure_scheduler(address) is None
        # the client's certificate from the config keys a user sets (or DASK_DISTRIBUTED__COMM__TLS__...)
        tls = {"distributed.comm.tls.ca-file": pki["ca"], "distributed.comm.tls.client.cert": pki["cert"],
               "distributed.comm.tls.client.key": pki["key"], "distributed.comm.require-encryption": True}
        with dask.config.set(tls):
            m = render_split(root, entries, classes, tmp_path / "tls", "test", s, scheduler=address, progress=False)
        assert m == local and files(tmp_path / "tls") == files(tmp_path / "local")
        # no client certificate: the scheduler refuses the connection
        with dask.config.set({"distributed.comm.tls.ca-file": pki["ca"], "distributed.comm.timeouts.connect": "3s"}):
            with pytest.raises(DatasetError, match="Dask scheduler"):
                render_split(root, entries, classes, tmp_path / "nocert", "test", s, scheduler=address,
                             progress=False)
        assert not (tmp_path / "nocert" / "manifest.json").exists()


def test_plain_tcp_off_this_machine_is_warned_about():
    assert insecure_scheduler("tcp://127.0.0.1:8786") is None
    assert insecure_scheduler("tcp://localhost:8786") is None
    assert insecure_scheduler("tls://10.0.0.5:8786") is None
    why = insecure_scheduler("tcp://10.0.0.5:8786")
    assert "plain TCP" in why and "tls://" in why


def test_the_warning_is_given_before_connecting(tmp_path):
    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 1}, classes=["bed"])
    classes, entries = scan(root, "test")
    logs = []
    with pytest.warns(UserWarning, match="plain TCP"), pytest.raises(DatasetError, match="cannot reach"):
        render_split(root, entries, classes, tmp_path / "o", "test", DataSpec(), scheduler="tcp://192.0.2.1:9",
                     progress=False, log=logs.append)
    assert any("warning: tcp://192.0.2.1:9 is plain TCP" in x for x in logs)
