//! The names an expression term offers (see [`super`] for the list) and where each value
//! comes from.

use super::StencilKind;
use crate::expr::{Scope, Symbol};
use crate::terms::vector_strokes::StrokeConstraint;
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Side {
    Center,
    Neighbour,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Stroke {
    Theta,
    Weight,
    Has,
}

/// Where a name's value comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Source {
    Unknown { block: usize, comp: usize },
    Fixed { block: usize, comp: usize },
    Stroke(Stroke),
}

/// Every name of a term's scope, each bound to a slot: unknown slots become
/// [`Symbol::Var`], data slots [`Symbol::Data`], numbered separately.
pub(super) struct Names {
    pub scope: Scope,
    slots: Vec<(Side, Source)>,
    var_slots: Vec<usize>,
    data_slots: Vec<usize>,
}

impl Names {
    /// Names of the `unknown` and `fixed` blocks ((name, dim) each) and of the stroke data,
    /// at the center and, for edges, at the neighbour. Fails when a name is defined twice.
    pub fn new(
        stencil: StencilKind,
        unknown: &[(&str, usize)],
        fixed: &[(&str, usize)],
    ) -> Result<Self, String> {
        let sides: &[Side] = match stencil {
            StencilKind::Node => &[Side::Center],
            StencilKind::Edge => &[Side::Center, Side::Neighbour],
        };
        let mut slots: Vec<(Side, Source)> = Vec::new();
        let mut labels: Vec<(String, usize)> = Vec::new();
        for &side in sides {
            let suffix = if side == Side::Center { "" } else { "_j" };
            let mut add = |names: Vec<String>, src| {
                slots.push((side, src));
                labels.extend(names.into_iter().map(|n| (n, slots.len() - 1)));
            };
            for (list, is_unknown) in [(unknown, true), (fixed, false)] {
                for (block, &(name, dim)) in list.iter().enumerate() {
                    for comp in 0..dim {
                        let src = if is_unknown {
                            Source::Unknown { block, comp }
                        } else {
                            Source::Fixed { block, comp }
                        };
                        add(component_names(name, dim, comp, suffix), src);
                    }
                }
            }
            for (label, s) in [
                ("theta", Stroke::Theta),
                ("w_stroke", Stroke::Weight),
                ("has_stroke", Stroke::Has),
            ] {
                add(vec![format!("{label}{suffix}")], Source::Stroke(s));
            }
        }
        let (mut var_slots, mut data_slots) = (Vec::new(), Vec::new());
        let symbols: Vec<Symbol> = (0..slots.len())
            .map(|k| {
                if matches!(slots[k].1, Source::Unknown { .. }) {
                    var_slots.push(k);
                    Symbol::Var(var_slots.len() - 1)
                } else {
                    data_slots.push(k);
                    Symbol::Data(data_slots.len() - 1)
                }
            })
            .collect();
        let mut scope = Scope::new();
        scope.define("pi", Symbol::Const(PI));
        for (label, slot) in &labels {
            if scope.get(label).is_some() {
                return Err(format!("the name `{label}` is defined twice"));
            }
            scope.define(label, symbols[*slot]);
        }
        Ok(Names {
            scope,
            slots,
            var_slots,
            data_slots,
        })
    }

    /// Where unknown k of the scope comes from.
    pub fn var(&self, k: usize) -> (Side, Source) {
        self.slots[self.var_slots[k]]
    }

    /// Where data value k of the scope comes from.
    pub fn data(&self, k: usize) -> (Side, Source) {
        self.slots[self.data_slots[k]]
    }
}

/// Names of component `comp` of a block (its aliases included), with `suffix` after the
/// block name.
fn component_names(block: &str, dim: usize, comp: usize, suffix: &str) -> Vec<String> {
    let axis = match (dim, comp) {
        (1, _) => String::new(),
        (2 | 3, c) => format!(".{}", ["x", "y", "z"][c]),
        (_, c) => format!(".{c}"),
    };
    let mut out = vec![format!("{block}{suffix}{axis}")];
    if block == "z" && dim == 2 {
        out.push(format!("{}_z{suffix}", ["u", "v"][comp]));
    }
    out
}

/// Stroke angle, weight and presence per node.
pub(super) struct StrokeData {
    theta: Vec<f64>,
    weight: Vec<f64>,
    has: Vec<bool>,
}

impl StrokeData {
    pub fn new(n_nodes: usize, strokes: &[StrokeConstraint]) -> Self {
        let mut d = StrokeData {
            theta: vec![0.0; n_nodes],
            weight: vec![0.0; n_nodes],
            has: vec![false; n_nodes],
        };
        for s in strokes {
            let k = s.node as usize;
            d.theta[k] = s.theta;
            d.weight[k] = s.weight;
            d.has[k] = true;
        }
        d
    }

    pub fn get(&self, node: u32, what: Stroke) -> f64 {
        let k = node as usize;
        match what {
            Stroke::Theta => self.theta[k],
            Stroke::Weight => self.weight[k],
            Stroke::Has => f64::from(u8::from(self.has[k])),
        }
    }
}
