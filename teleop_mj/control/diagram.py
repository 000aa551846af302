"""A run as a diagram: blocks with named ports, signals with a shape, and the wires between them, as data.

One builder (``build``) wires every run: the operator drives the plant; the plant's two sites are read by
the sensors; the controller is either one centralised law, or a master half and a slave half joined by a
forward link (master -> slave) and a backward link (slave -> master), each half with its passivity port when
it has one (TDPA); the torques reach the motors through the computation delay; the log reads every block's
logged signals. The blocks are the controller's own (their declared PAYLOAD, LOG, energy): nothing here
knows a controller class.

A signal's ``shape`` is () for a scalar and (n,) for n named fields (a packet's payload, a half's log): the
n-DOF arms make the site readings vectors without a second wiring. The compiled engine takes the sizes of
the two-site path from here (``sizes``), and ``teleop-mj controllers --diagram NAME`` prints it; summary.json
holds it under "diagram".
"""

from __future__ import annotations

from dataclasses import dataclass, field

# a site's reading: encoder [rad, rad/s], force sensor [N] (the hand's at the master, the body's at the slave),
# contact switch
READING = {"master": ("q_m", "dq_m", "f_h", "contact_h"), "slave": ("q_s", "dq_s", "f_e", "contact_e")}
LOGGED = ("u_P", "u_F", "d_P_hat", "d_F_hat", "saturated")


@dataclass(frozen=True)
class Signal:
    """What a port carries: a name, a shape (() a scalar, (n,) n fields), the fields' names and a unit."""

    name: str
    shape: tuple = ()
    fields: tuple = ()
    unit: str = ""

    @classmethod
    def of(cls, name: str, fields: tuple, unit: str = "") -> Signal:
        return cls(name, (len(fields),), tuple(fields), unit)

    @property
    def size(self) -> int:
        n = 1
        for d in self.shape:
            n *= d
        return n

    def to_dict(self) -> dict:
        out = {"name": self.name, "shape": list(self.shape)}
        if self.fields:
            out["fields"] = list(self.fields)
        if self.unit:
            out["unit"] = self.unit
        return out


@dataclass(frozen=True)
class Block:
    """A block: its name, what it is, its input and output ports (port name -> Signal)."""

    name: str
    kind: str
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind,
                "inputs": {p: s.to_dict() for p, s in self.inputs.items()},
                "outputs": {p: s.to_dict() for p, s in self.outputs.items()}}


@dataclass(frozen=True)
class Diagram:
    """Blocks and wires ("block.port" -> "block.port"); ``check`` holds every wire to ports that exist and agree."""

    name: str
    blocks: tuple
    wires: tuple

    def block(self, name: str) -> Block:
        return next(b for b in self.blocks if b.name == name)

    def signal(self, end: str) -> Signal:
        """The signal at "block.port" (an output, else an input)."""
        b, p = end.split(".")
        blk = self.block(b)
        return blk.outputs[p] if p in blk.outputs else blk.inputs[p]

    def check(self) -> None:
        for src, dst in self.wires:
            a, b = self.signal(src), self.signal(dst)
            if a.shape != b.shape:
                raise ValueError(f"diagram {self.name}: wire {src} -> {dst} joins shapes {a.shape} and {b.shape}")

    def to_dict(self) -> dict:
        return {"name": self.name, "blocks": [b.to_dict() for b in self.blocks],
                "wires": [{"from": s, "to": d} for s, d in self.wires]}

    def text(self) -> str:
        """The diagram for a terminal: each block with its ports, then each wire with its signal's shape."""
        def ports(d: dict) -> str:
            return ", ".join(f"{p}{list(s.shape) if s.shape else ''}" for p, s in d.items()) or "-"

        lines = [f"diagram of {self.name}:", "", "blocks (inputs -> outputs):"]
        w = max(len(b.name) for b in self.blocks)
        lines += [f"  {b.name:<{w}}  [{b.kind}]  {ports(b.inputs)} -> {ports(b.outputs)}" for b in self.blocks]
        lines += ["", "wires:"]
        for src, dst in self.wires:
            s = self.signal(src)
            what = f" ({', '.join(s.fields)})" if s.fields else ""
            lines.append(f"  {src} -> {dst}{what}")
        return "\n".join(lines)


def _site(side: str) -> Signal:
    return Signal.of(f"reading{'_m' if side == 'master' else '_s'}", READING[side])


def build(c) -> Diagram:
    """The diagram of a run of controller object ``c`` (teleop_mj.control.registry.build's): a centralised law,
    or two halves (``c.master``, ``c.slave``) over the channel; their ports from what each half declares."""
    name = getattr(c, "name", type(c).__name__)
    tau = {"tau_m": Signal("tau_m", unit="N m"), "tau_s": Signal("tau_s", unit="N m")}
    blocks = [Block("operator", "operator's path and hand", outputs={"s_ref": Signal("s_h_ref", unit="m")}),
              Block("plant", "MuJoCo lift rig", inputs={"s_ref": Signal("s_h_ref", unit="m"), **tau},
                    outputs={"master": _site("master"), "slave": _site("slave"),
                             "state": Signal.of("state", ("s_h", "s_h_ref", "s_e", "ds_e"))}),
              Block("sensors", "sensor noise", inputs={"master": _site("master"), "slave": _site("slave")},
                    outputs={"master": _site("master"), "slave": _site("slave")}),
              Block("motors", "computation delay", inputs=dict(tau), outputs=dict(tau))]
    wires = [("operator.s_ref", "plant.s_ref"), ("plant.master", "sensors.master"), ("plant.slave", "sensors.slave"),
             ("motors.tau_m", "plant.tau_m"), ("motors.tau_s", "plant.tau_s")]
    logged = Signal.of("logged", LOGGED)
    log_in = {"plant": Signal.of("state", ("s_h", "s_h_ref", "s_e", "ds_e")), **tau, "controller": logged}
    master, slave = getattr(c, "master", None), getattr(c, "slave", None)
    if master is None:
        blocks.append(Block("law", "centralised law", inputs={"master": _site("master"), "slave": _site("slave")},
                            outputs={**tau, "logged": logged}))
        wires += [("sensors.master", "law.master"), ("sensors.slave", "law.slave"), ("law.tau_m", "motors.tau_m"),
                  ("law.tau_s", "motors.tau_s"), ("law.logged", "log.controller")]
    else:
        net: list = []
        for half, other, link, back in ((master, slave, "forward", "backward"), (slave, master, "backward", "forward")):
            side = half.side
            x = "_m" if side == "master" else "_s"
            payload = Signal.of(f"payload{x}", tuple(half.PAYLOAD))
            remote = Signal.of(f"payload{'_s' if side == 'master' else '_m'}", tuple(other.PAYLOAD))
            own = own_log(half)
            outputs = {"payload": payload, "tau": Signal(f"tau{x}", unit="N m"), "logged": logged}
            inputs = {"local": _site(side), "remote": remote}
            if own:
                outputs["log"] = Signal.of(f"log{x}", own)
            if _energy(half):  # the power pair at its channel port, and the damping its passivity port applies
                outputs["power"] = Signal.of(f"power{x}", ("F", "v"))
                inputs["damping"] = Signal(f"damping{x}")
            blocks.append(Block(side, f"{side} half", inputs=inputs, outputs=outputs))
            blocks.append(Block(link, f"link {side} -> {other.side}", inputs={"payload": payload},
                                outputs={"held": payload, "stats": Signal.of("stats", ("age", "arrived", "lost"))}))
            wires += [(f"sensors.{side}", f"{side}.local"), (f"{side}.payload", f"{link}.payload"),
                      (f"{back}.held", f"{side}.remote"), (f"{side}.tau", f"motors.tau{x}")]
            if own:
                net.append((f"{side}.log", f"log.{side}"))
            if _energy(half):  # its passivity port: the energy balance W it keeps (E_net = W_m + W_s)
                blocks.append(Block(f"passivity{x}", "TDPA port (the other side's E_in travels in the payload)",
                                    inputs={"power": Signal.of(f"power{x}", ("F", "v"))},
                                    outputs={"W": Signal(f"W{x}", unit="J"), "damping": Signal(f"damping{x}")}))
                wires += [(f"{side}.power", f"passivity{x}.power"), (f"passivity{x}.damping", f"{side}.damping"),
                          (f"passivity{x}.W", f"log.W{x}")]
                log_in[f"W{x}"] = Signal(f"W{x}", unit="J")
            log_in[f"rx{x}"] = remote
            log_in[f"{link}_stats"] = Signal.of("stats", ("age", "arrived", "lost"))
            wires += [(f"{back}.held", f"log.rx{x}"), (f"{link}.stats", f"log.{link}_stats")]
            if own:
                log_in[side] = Signal.of(f"log{x}", own)
        wires += [("master.logged", "log.controller")] + net
    wires += [("plant.state", "log.plant"), ("motors.tau_m", "log.tau_m"), ("motors.tau_s", "log.tau_s")]
    blocks.append(Block("log", "log rows", inputs=log_in))
    d = Diagram(name, tuple(blocks), tuple(wires))
    d.check()
    return d


def _energy(half) -> bool:
    return bool(getattr(half, "energy", False)) or hasattr(half, "W")


# a network row's first columns, whatever the halves (teleop_mj.engine.plugin_kernels.NET_FIXED of them)
NET_FIXED = ("rx_age_m", "rx_age_s", "arrived_m", "arrived_s", "lost_ms", "lost_sm")


def own_log(half) -> tuple:
    """The names of a half's own network columns: a CompiledHalf's log_names, a Python half's LOG."""
    return tuple(getattr(half, "log_names", None) or getattr(half, "LOG", ()))


def network_columns(master, slave) -> tuple:
    """TwoSites.NETWORK_COLUMNS, the network row's layout: NET_FIXED, the remote payloads as received (the
    slave's at the master, then the master's at the slave), each half's own columns, and E_net when both keep
    an energy balance."""
    names = [f"{n}_rx" for n in slave.PAYLOAD] + [f"{n}_rx" for n in master.PAYLOAD]
    return (*NET_FIXED, *names, *own_log(master), *own_log(slave),
            *(("E_net",) if _energy(master) and _energy(slave) else ()))


def sizes(d: Diagram) -> dict:
    """What the compiled engine's two-site path needs from the wiring: the payloads' lengths (n_m, n_s), the
    halves' own log columns (log_m, log_s), and whether both keep an energy balance (energy)."""
    names = {b.name for b in d.blocks}
    if "master" not in names:
        return {}

    def own(side):
        out = d.block(side).outputs
        return out["log"].size if "log" in out else 0

    return {"n_m": d.signal("forward.payload").size, "n_s": d.signal("backward.payload").size,
            "log_m": own("master"), "log_s": own("slave"),
            "energy": "passivity_m" in names and "passivity_s" in names}
