// The plan's goal tree, as the run header describes it, plus target goals as they appear.

export const VIRTUAL_TARGETS = "Targets (discovered)";

/**
 * One node per goal: name, parent, children (names, in plan order), leaf, kind,
 * x/y/z (null when the goal is not at a place), priority, locks, and `dynamic`
 * for goals the plan did not list (discovered targets, goals first met in events).
 */
export class PlanTree {
  constructor(plan) {
    this.name = plan.name || "mission";
    this.origin = plan.origin || null;
    this.nodes = new Map();
    this.roots = [];
    this.version = 0;
    const goals = Array.isArray(plan.goals) ? plan.goals : [];
    for (const g of goals) {
      if (!g || typeof g.name !== "string" || this.nodes.has(g.name)) continue;
      this.nodes.set(g.name, this._node(g, false));
    }
    for (const node of this.nodes.values()) {
      const parent = node.parent !== null ? this.nodes.get(node.parent) : undefined;
      if (parent) parent.children.push(node.name);
      else { node.parent = null; this.roots.push(node.name); }
    }
    this.targetContainer = this._findTargetContainer(goals);
    this._reorder();
  }

  _node(g, dynamic) {
    const num = (v) => (typeof v === "number" && isFinite(v) ? v : null);
    return {
      name: g.name,
      parent: typeof g.parent === "string" ? g.parent : null,
      children: [],
      leaf: g.leaf !== undefined ? !!g.leaf : true,
      kind: g.kind || null,
      x: num(g.x), y: num(g.y), z: num(g.z),
      priority: g.priority ?? null,
      executionLock: !!g.execution_lock,
      completionLock: !!g.completion_lock,
      depends: Array.isArray(g.depends) ? g.depends.filter((d) => typeof d === "string") : [],
      dynamic,
      target: !!g.target,
    };
  }

  _findTargetContainer(goals) {
    for (const g of goals) {
      if (g && (g.target_container === true || g.target_template || g.targets === true) &&
          this.nodes.has(g.name)) return g.name;
    }
    for (const name of ["Targets", "Target", "Inspect", "Investigate"]) {
      const n = this.nodes.get(name);
      if (n && !n.leaf) return name;
    }
    return null;
  }

  _reorder() {
    // Depth-first document order, and each node's depth; recomputed when goals are added.
    this.order = [];
    const visit = (name, depth) => {
      const node = this.nodes.get(name);
      node.depth = depth;
      this.order.push(name);
      for (const c of node.children) visit(c, depth + 1);
    };
    for (const r of this.roots) visit(r, 0);
    this.version++;
  }

  has(name) { return this.nodes.has(name); }
  get(name) { return this.nodes.get(name); }

  /** Add the goal for a discovered target (idempotent); returns the node. */
  addTarget(name, x, y, z = 0) {
    const existing = this.nodes.get(name);
    if (existing) {
      if (existing.x === null && typeof x === "number") { existing.x = x; existing.y = y; existing.z = z; this.version++; }
      return existing;
    }
    let parent = this.targetContainer;
    if (parent === null) {
      if (!this.nodes.has(VIRTUAL_TARGETS)) {
        this.nodes.set(VIRTUAL_TARGETS, this._node({ name: VIRTUAL_TARGETS, parent: null, leaf: false }, true));
        this.roots.push(VIRTUAL_TARGETS);
      }
      parent = VIRTUAL_TARGETS;
    }
    const node = this._node({ name, parent, leaf: true, kind: "target", x, y, z, target: true }, true);
    this.nodes.set(name, node);
    this.nodes.get(parent).children.push(name);
    this._reorder();
    return node;
  }

  /** A goal named in an event but not in the plan: file it where it most likely belongs. */
  ensure(name) {
    if (this.nodes.has(name)) return this.nodes.get(name);
    if (/^Target\b/.test(name)) return this.addTarget(name, null, null, null);
    const node = this._node({ name, parent: null, leaf: true }, true);
    this.nodes.set(name, node);
    this.roots.push(name);
    this._reorder();
    return node;
  }

  ancestors(name) {
    const out = [];
    let node = this.nodes.get(name);
    while (node && node.parent !== null) {
      out.push(node.parent);
      node = this.nodes.get(node.parent);
    }
    return out;
  }

  /** Every descendant of `name` (not itself), depth first. */
  descendants(name) {
    const out = [];
    const stack = [...(this.nodes.get(name)?.children || [])].reverse();
    while (stack.length) {
      const n = stack.pop();
      out.push(n);
      const kids = this.nodes.get(n).children;
      for (let i = kids.length - 1; i >= 0; i--) stack.push(kids[i]);
    }
    return out;
  }

  /**
   * Waypoint legs as segments: for every goal whose children include placed leaves,
   * one segment from each such child to the next, keyed by the goal reached (the later one).
   */
  segments() {
    if (this._segVersion === this.version) return this._segments;
    const segs = [];
    for (const node of this.nodes.values()) {
      if (node.leaf) continue;
      let prev = null;
      for (const c of node.children) {
        const child = this.nodes.get(c);
        if (!child.leaf || child.x === null || child.kind === "target") { prev = null; continue; }
        if (prev) segs.push({ goal: c, x0: prev.x, y0: prev.y, x1: child.x, y1: child.y });
        prev = child;
      }
    }
    this._segments = segs;
    this._segVersion = this.version;
    return segs;
  }

  /** Leaves that are somewhere (waypoints, targets, holds at a point). */
  placedLeaves() {
    const out = [];
    for (const name of this.order) {
      const n = this.nodes.get(name);
      if (n.leaf && n.x !== null && n.y !== null) out.push(n);
    }
    return out;
  }
}
