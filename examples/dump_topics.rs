fn main() {
    let p = std::env::args().nth(1).expect("path");
    let mut r =
        manipulens::source::rosbag1::BagReader::open(std::path::Path::new(&p)).expect("open");
    let mut i = 0;
    while let Some(m) = r.next_message().expect("msg") {
        let t = m.connection.map(|c| c.topic.clone()).unwrap_or_default();
        if !t.contains("image") || i < 3 {
            println!("{i} {} {t} {}", m.time_ns, m.data.len());
        }
        i += 1;
    }
    println!("chunks {}", r.chunks_read());
}
