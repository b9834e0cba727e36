//! Models make candle single-threaded unless the user chose a thread count.

#[test]
fn constructing_a_model_pins_candle_to_one_thread() {
    let preset = std::env::var("RAYON_NUM_THREADS").ok();
    let _dqn = arena_nn::Dqn::new(Default::default()).unwrap();
    match preset {
        None => assert_eq!(arena_nn::threads::candle_threads(), 1),
        Some(n) => assert_eq!(
            std::env::var("RAYON_NUM_THREADS").unwrap(),
            n,
            "user value kept"
        ),
    }
}
