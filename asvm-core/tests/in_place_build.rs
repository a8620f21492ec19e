//! Building and converting models in place (`Model::add_class`, `Model::convert_into`): the same
//! model, byte for byte, as the by-value paths (`Class::new` + `Model::push_class`,
//! `Model::convert`), and the same capacity errors.

use asvm_core::{BaseDs, Capacity, Centre, Class, Model};

type Small<T> = Model<T, 2, 3, 8, 1>;

fn base<T: asvm_core::Scalar>() -> BaseDs<T, 2, 1> {
    let c = T::from_f64;
    BaseDs::linear([[c(-1.0), c(0.2)], [c(0.0), c(-0.5)]], [[c(1.0), c(0.0)], [c(0.0), c(1.0)]]).unwrap()
}

fn centres(k: usize) -> Vec<Centre<f64, 2>> {
    (0..5)
        .map(|i| {
            let t = (i + 7 * k) as f64;
            Centre::new([0.1 * t, -0.03 * t], 0.5 - 0.1 * t, 0.01 * t, [t.cos(), t.sin()])
        })
        .collect()
}

fn by_value() -> Box<Small<f64>> {
    let mut m = Box::new(Small::<f64>::new(0.05, 0.1));
    for k in 0..2 {
        let mut c = Class::new(&format!("class{k}"), [k as f64, 1.0], 2.5, -0.3, [0.1, 0.2], base()).unwrap();
        c.curvature = [[0.01, 0.002], [0.002, 0.03]];
        c.set_centres(&centres(k)).unwrap();
        m.push_class(c).unwrap();
    }
    m
}

fn in_place() -> Box<Small<f64>> {
    let mut m = Small::<f64>::boxed();
    (m.epsilon, m.fade_radius) = (0.05, 0.1);
    for k in 0..2 {
        let c = m.add_class(&format!("class{k}"), [k as f64, 1.0], 2.5, -0.3, [0.1, 0.2], base()).unwrap();
        c.curvature = [[0.01, 0.002], [0.002, 0.03]];
        c.set_centres(&centres(k)).unwrap();
    }
    m
}

fn bytes<T: asvm_core::Scalar>(m: &Small<T>) -> Vec<u8> {
    let mut out = vec![0u8; 1 << 16];
    let n = m.to_bytes(&mut out).unwrap();
    out.truncate(n);
    out
}

#[test]
fn add_class_builds_the_model_push_class_builds() {
    assert_eq!(bytes(&in_place()), bytes(&by_value()));
    let x = [0.3, -0.2];
    assert_eq!(in_place().classes[1].value(&x), by_value().classes[1].value(&x));
}

#[test]
fn convert_into_gives_what_convert_gives_and_replaces_the_old_classes() {
    let m = by_value();
    let mut out = Small::<f32>::boxed();
    // A class already there must go.
    out.add_class("stale", [9.0, 9.0], 1.0, 0.0, [0.0, 0.0], base()).unwrap();
    m.convert_into(&mut out);
    assert_eq!(out.classes.len(), 2);
    assert_eq!(bytes(&*out), bytes(&m.convert::<f32>()));
    // Into f64 and back is exact for values that came from f32.
    let mut back = Small::<f64>::boxed();
    out.convert_into(&mut back);
    assert_eq!(bytes(&back.convert::<f32>()), bytes(&*out));
}

#[test]
fn add_class_capacity_errors_are_those_of_new_and_push_class() {
    let mut m = Small::<f64>::boxed();
    let long = "x".repeat(200);
    let e = m.add_class(&long, [0.0; 2], 1.0, 0.0, [0.0; 2], base()).unwrap_err();
    assert_eq!(e.what, Capacity::LabelBytes);
    assert_eq!(m.classes.len(), 0, "a refused class leaves nothing behind");
    for k in 0..3 {
        m.add_class(&format!("c{k}"), [0.0; 2], 1.0, 0.0, [0.0; 2], base()).unwrap();
    }
    let e = m.add_class("c3", [0.0; 2], 1.0, 0.0, [0.0; 2], base()).unwrap_err();
    assert_eq!((e.what, e.needed, e.capacity), (Capacity::Classes, 4, 3));
    let too_many: Vec<_> = (0..9).map(|i| Centre::new([i as f64, 0.0], 1.0, 0.0, [1.0, 0.0])).collect();
    let e = m.classes[0].set_centres(&too_many).unwrap_err();
    assert_eq!((e.what, e.needed, e.capacity), (Capacity::Centres, 9, 8));
}
