"""The deployment files agree with the code: stage resources parse, and every custom resource a stage
asks for is offered by some worker (else its tries would wait forever)."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from services.settings import Settings
from workers.stage_specs import product_stages

INFRA = Path(__file__).resolve().parents[2] / "infra"


def _offered(ray_start: str) -> set[str]:
    if "--resources=" not in ray_start:
        return set()
    return set(json.loads(ray_start.split("--resources=")[1].split("'")[1]))


def _asked(stage_resources: str) -> set[str]:
    specs = product_stages(Settings(stage_resources=json.loads(stage_resources)).stage_resources)
    return {name for spec in specs for name in spec.resources}


def test_compose_workers_offer_what_the_stages_ask_for():
    compose = yaml.safe_load((INFRA / "docker-compose.yml").read_text())
    services = compose["services"]
    assert {"postgres", "ray-head", "ray-cpu", "ray-gpu", "api"} <= set(services)
    asked = _asked(services["api"]["environment"]["UNIMO_STAGE_RESOURCES"])
    offered = set().union(*(_offered(s.get("command", "")) for s in services.values()))
    assert asked and asked <= offered, (asked, offered)
    assert services["api"]["environment"]["UNIMO_DATABASE_URL"].startswith("postgresql")


def test_kuberay_groups_autoscale_and_offer_the_pinned_resources():
    cluster = yaml.safe_load((INFRA / "k8s" / "raycluster.yaml").read_text())
    groups = {g["groupName"]: g for g in cluster["spec"]["workerGroupSpecs"]}
    assert set(groups) == {"cpu", "gpu-generation", "gpu-tracking"}
    assert cluster["spec"]["enableInTreeAutoscaling"] is True
    offered = set()
    for group in groups.values():
        assert 0 <= group["minReplicas"] <= group["maxReplicas"]
        if "resources" in group["rayStartParams"]:
            offered |= set(json.loads(json.loads(group["rayStartParams"]["resources"])))
    job = yaml.safe_load((INFRA / "k8s" / "rayjob.yaml").read_text())
    job_env = yaml.safe_load(job["spec"]["runtimeEnvYAML"])["env_vars"]
    deployment = next(yaml.safe_load_all((INFRA / "k8s" / "control-plane.yaml").read_text()))
    env = {e["name"]: e.get("value") for e in deployment["spec"]["template"]["spec"]["containers"][0]["env"]}
    for resources in (job_env["UNIMO_STAGE_RESOURCES"], env["UNIMO_STAGE_RESOURCES"]):
        asked = _asked(resources)
        assert asked and asked <= offered, (asked, offered)
    assert job["spec"]["entrypoint"].startswith("unimo run")


def _env(container: dict) -> dict:
    return {e["name"]: e.get("value", e.get("valueFrom")) for e in container.get("env", [])}


def test_every_ray_process_and_driver_runs_with_the_clusters_token():
    """Ray's ports listen on every interface: token authentication is what keeps strangers from running code."""
    cluster = yaml.safe_load((INFRA / "k8s" / "raycluster.yaml").read_text())["spec"]
    pods = [cluster["headGroupSpec"]] + cluster["workerGroupSpecs"]
    deployment = next(yaml.safe_load_all((INFRA / "k8s" / "control-plane.yaml").read_text()))
    job = yaml.safe_load((INFRA / "k8s" / "rayjob.yaml").read_text())["spec"]
    containers = [c for pod in pods for c in pod["template"]["spec"]["containers"]]
    containers += (
        deployment["spec"]["template"]["spec"]["containers"] + job["submitterPodTemplate"]["spec"]["containers"]
    )
    for container in containers:
        env = _env(container)
        assert env["RAY_AUTH_MODE"] == "token", container["name"]
        assert env["RAY_AUTH_TOKEN"] == {"secretKeyRef": {"name": "unimo-ray-token", "key": "token"}}
    compose = yaml.safe_load((INFRA / "docker-compose.yml").read_text())["services"]
    for name in ("ray-head", "ray-cpu", "ray-gpu", "api"):
        assert compose[name]["environment"]["RAY_AUTH_MODE"] == "token"
        assert compose[name]["environment"]["RAY_AUTH_TOKEN"].startswith("${UNIMO_RAY_TOKEN:?")
    assert compose["api"]["ports"] == ["127.0.0.1:8000:8000"] and "ports" not in compose["ray-head"]
