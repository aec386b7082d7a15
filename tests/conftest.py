"""Shared fixtures: the paper scenario, its design, and one closed-loop run of
every controller (simulated once per test session, then only read)."""

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from acrobot_drake.compare import run_comparison
from acrobot_drake.design import design_for
from acrobot_drake.plant import model_file
from acrobot_drake.scenario import Scenario


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture(scope="session")
def design(scenario):
    return design_for(scenario)


@pytest.fixture(scope="session")
def paper_runs(scenario):
    """The paper's experiment for lqr, mpc, mpc_paper and passive (u = 0)."""
    return run_comparison(scenario=dataclasses.replace(scenario, controllers=["lqr", "mpc", "mpc_paper", "passive"]))


@pytest.fixture(scope="session")
def urdf_parameters() -> dict:
    """The physical parameters read straight from the URDF's XML (not through
    Drake), plus g, which a URDF cannot hold (Drake's default gravity)."""
    root = ET.parse(model_file()).getroot()

    def link(name):
        return root.find(f"./link[@name='{name}']")

    def com_z(name):
        return float(link(name).find("inertial/origin").get("xyz").split()[2])

    def iyy(name):
        return float(link(name).find("inertial/inertia").get("iyy"))

    def mass(name):
        return float(link(name).find("inertial/mass").get("value"))

    elbow = root.find("./joint[@name='elbow']")
    return {
        "m1": mass("link1"),
        "m2": mass("link2"),
        "L1": float(elbow.find("origin").get("xyz").split()[2]),
        "Lc1": com_z("link1"),
        "Lc2": com_z("link2"),
        "J1": iyy("link1"),
        "J2": iyy("link2"),
        "g": 9.81,
    }


class PaperModel:
    """The paper's equations of motion (its section 2, docs/paper.md), written out here
    independently of the package, for the tests to check the URDF plant against.
    State in the paper's order [q1, q1dot, q2, q2dot]."""

    def __init__(self, p: dict):
        self.a1 = p["m1"] * p["Lc1"] ** 2 + p["m2"] * p["L1"] ** 2 + p["J1"]
        self.a2 = p["m2"] * p["Lc2"] ** 2 + p["J2"]
        self.a3 = p["m2"] * p["L1"] * p["Lc2"]
        self.a4 = (p["m1"] * p["Lc1"] + p["m2"] * p["L1"]) * p["g"]
        self.a5 = p["m2"] * p["Lc2"] * p["g"]

    def M(self, q2):
        c = np.cos(q2)
        return np.array(
            [[self.a1 + self.a2 + 2 * self.a3 * c, self.a2 + self.a3 * c], [self.a2 + self.a3 * c, self.a2]]
        )

    def C(self, q, qd):
        s = np.sin(q[1])
        return np.array([[-self.a3 * qd[1] * s, -self.a3 * (qd[0] + qd[1]) * s], [self.a3 * qd[0] * s, 0.0]])

    def G(self, q):
        s12 = np.sin(q[0] + q[1])
        return np.array([-self.a4 * np.sin(q[0]) - self.a5 * s12, -self.a5 * s12])

    def qdd(self, x, tau2):
        q, qd = np.array([x[0], x[2]]), np.array([x[1], x[3]])
        return np.linalg.solve(self.M(q[1]), np.array([0.0, tau2]) - self.C(q, qd) @ qd - self.G(q))

    def energy(self, x):
        """Total energy, J, of public state(s) x (..., 4)."""
        x = np.asarray(x)
        q1, w1, q2, w2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        c = np.cos(q2)
        kinetic = 0.5 * (
            (self.a1 + self.a2 + 2 * self.a3 * c) * w1**2 + 2 * (self.a2 + self.a3 * c) * w1 * w2 + self.a2 * w2**2
        )
        return kinetic + self.a4 * np.cos(q1) + self.a5 * np.cos(q1 + q2)


@pytest.fixture(scope="session")
def paper_model(urdf_parameters) -> PaperModel:
    return PaperModel(urdf_parameters)
