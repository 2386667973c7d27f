//! PixelGraph: node, edge and component counts on small masks; flat tables agree with the
//! petgraph graph; the skewed lattice's gradient matrix.

use bendfield::domain::{EdgeDir, Lattice, Mask, PixelGraph, Transition, NONE};

fn counts(picture: &str) -> (usize, usize, usize) {
    let g = PixelGraph::new(&Mask::from_ascii(picture));
    (g.n_nodes(), g.n_edges(), g.n_components())
}

#[test]
fn full_rectangle() {
    // 4x3: 12 nodes, 3*3 horizontal + 4*2 vertical edges.
    assert_eq!(counts("####\n####\n####"), (12, 17, 1));
}

#[test]
fn single_pixels_are_their_own_patches() {
    assert_eq!(counts("#..#\n....\n.#.."), (3, 0, 3));
}

#[test]
fn diagonal_contact_does_not_connect() {
    assert_eq!(counts("#.\n.#"), (2, 0, 2));
    assert_eq!(counts("##..\n##..\n..##\n..##"), (8, 8, 2));
}

#[test]
fn ring_with_a_hole() {
    // 5x5 ring of width 1 around a 3x3 hole: 16 nodes, 16 edges, one component.
    assert_eq!(counts("#####\n#...#\n#...#\n#...#\n#####"), (16, 16, 1));
}

#[test]
fn excluded_pixels_leave_the_graph_and_can_split_patches() {
    let mask = Mask::from_ascii("#####\n#####\n#####");
    let mut excluded = vec![false; 15];
    for row in 0..3 {
        excluded[row * 5 + 2] = true; // a vertical discontinuity stroke
    }
    let g = PixelGraph::build(&mask, Some(&excluded), Lattice::default());
    assert_eq!((g.n_nodes(), g.n_edges(), g.n_components()), (12, 14, 2));
    assert_eq!(g.component_sizes(), &[6, 6]);
    assert_eq!(g.node_at(2, 1), None);
}

#[test]
fn edges_join_right_and_upper_neighbours_and_tables_agree() {
    let g = PixelGraph::new(&Mask::from_ascii(".##\n###\n##."));
    for (e, &[i, j]) in g.edges().iter().enumerate() {
        let (pi, pj) = (g.pixel(i), g.pixel(j));
        match g.edge_dir(e as u32) {
            EdgeDir::Right => assert_eq!((pj[0], pj[1]), (pi[0] + 1, pi[1])),
            EdgeDir::Up => assert_eq!((pj[0], pj[1] + 1), (pi[0], pi[1])),
        }
        let (d, back) = if g.edge_dir(e as u32) == EdgeDir::Right {
            (0, 2)
        } else {
            (1, 3)
        };
        assert_eq!(g.neighbours()[i as usize][d], j);
        assert_eq!(g.neighbours()[j as usize][back], i);
        assert_eq!(g.node_edges()[i as usize][d], e as u32);
    }
    // CSR holds every neighbour once per direction.
    let (off, nodes, _) = g.csr();
    for i in 0..g.n_nodes() {
        let listed: Vec<u32> = nodes[off[i] as usize..off[i + 1] as usize].to_vec();
        let table: Vec<u32> = g.neighbours()[i]
            .iter()
            .copied()
            .filter(|&n| n != NONE)
            .collect();
        assert_eq!(listed, table);
    }
    assert_eq!(g.graph().edge_count(), g.n_edges());
    assert_eq!(g.graph().node_count(), g.n_nodes());
}

#[test]
fn transitions_live_on_petgraph_edges() {
    let mut g = PixelGraph::new(&Mask::full(3, 2));
    assert!(g.transitions().iter().all(|&p| p == 0));
    g.set_transition(2, Transition { p: -3, fixed: true });
    assert_eq!(g.transition(2), Transition { p: -3, fixed: true });
    assert_eq!(g.transitions()[2], -3);
}

#[test]
fn skewed_lattice_gradient_recovers_linear_functions() {
    let lat = Lattice::skewed([1.0, 0.0], [0.5, 0.8]).unwrap();
    let gm = lat.gradient_matrix();
    let grad = [0.3, -1.7];
    let f = |p: [f64; 2]| grad[0] * p[0] + grad[1] * p[1];
    let (d1, d2) = (f(lat.a1), f(lat.a2));
    let g = [gm[0][0] * d1 + gm[0][1] * d2, gm[1][0] * d1 + gm[1][1] * d2];
    assert!((g[0] - grad[0]).abs() < 1e-14 && (g[1] - grad[1]).abs() < 1e-14);
    assert!((lat.cell_area() - 0.8).abs() < 1e-15);
    assert!(Lattice::skewed([1.0, 1.0], [2.0, 2.0]).is_none());
    // Positions: row 0 is the top, y up.
    assert_eq!(lat.position(2, 0, 3), [2.0 + 2.0 * 0.5, 2.0 * 0.8]);
}

#[test]
fn components_are_labelled_in_row_major_order() {
    let g = PixelGraph::new(&Mask::from_ascii("..#\n#..\n#.#"));
    // First pixels in row-major order: [2,0], [0,1], [2,2].
    assert_eq!(g.n_components(), 3);
    assert_eq!(g.components()[g.node_at(2, 0).unwrap() as usize], 0);
    assert_eq!(g.components()[g.node_at(0, 2).unwrap() as usize], 1);
    assert_eq!(g.components()[g.node_at(2, 2).unwrap() as usize], 2);
}
