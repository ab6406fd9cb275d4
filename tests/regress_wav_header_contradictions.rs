//! Regression (session 22's input audit): WAV headers that contradict themselves were read
//! silently: a second, different fmt chunk (the later one, 8 kHz, won), and a
//! WAVE_FORMAT_EXTENSIBLE header declaring 20 valid bits in 16-bit samples. Each is now
//! refused as not a usable WAV, with the reason. 0 valid bits (written by some tools for
//! "all of them") and an identical second fmt chunk still read (review of the fix).

use vtinv::analysis::probe_wav;

fn fmt_chunk(rate: u32, extensible_valid_bits: Option<u16>) -> Vec<u8> {
    let mut b = Vec::new();
    let ext = extensible_valid_bits.is_some();
    b.extend_from_slice(b"fmt ");
    b.extend_from_slice(&(if ext { 40u32 } else { 16u32 }).to_le_bytes());
    b.extend_from_slice(&(if ext { 0xFFFEu16 } else { 1u16 }).to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes()); // channels
    b.extend_from_slice(&rate.to_le_bytes());
    b.extend_from_slice(&(rate * 2).to_le_bytes()); // byte rate
    b.extend_from_slice(&2u16.to_le_bytes()); // block align
    b.extend_from_slice(&16u16.to_le_bytes()); // bits
    if let Some(valid) = extensible_valid_bits {
        b.extend_from_slice(&22u16.to_le_bytes()); // cbSize
        b.extend_from_slice(&valid.to_le_bytes());
        b.extend_from_slice(&4u32.to_le_bytes()); // channel mask
                                                  // KSDATAFORMAT_SUBTYPE_PCM
        b.extend_from_slice(&[
            1, 0, 0, 0, 0, 0, 0x10, 0, 0x80, 0, 0, 0xAA, 0, 0x38, 0x9B, 0x71,
        ]);
    }
    b
}

fn wav(chunks: &[Vec<u8>]) -> Vec<u8> {
    let mut body = b"WAVE".to_vec();
    for c in chunks {
        body.extend_from_slice(c);
    }
    let samples = 16000usize;
    body.extend_from_slice(b"data");
    body.extend_from_slice(&(2 * samples as u32).to_le_bytes());
    for i in 0..samples {
        let v = ((i as f64 * 0.05).sin() * 8000.0) as i16;
        body.extend_from_slice(&v.to_le_bytes());
    }
    let mut out = b"RIFF".to_vec();
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

#[test]
fn contradictory_wav_headers_are_refused() {
    let dir = std::env::temp_dir().join(format!("vtinv-regress-wav-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let case = |name: &str, bytes: Vec<u8>| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        probe_wav(&p)
    };
    // The well-formed versions read.
    assert!(case("plain.wav", wav(&[fmt_chunk(16000, None)])).is_ok());
    assert!(case("ext16.wav", wav(&[fmt_chunk(16000, Some(16))])).is_ok());
    assert!(case("ext12.wav", wav(&[fmt_chunk(16000, Some(12))])).is_ok());
    assert!(case("ext0.wav", wav(&[fmt_chunk(16000, Some(0))])).is_ok());
    let same = [fmt_chunk(16000, None), fmt_chunk(16000, None)];
    assert_eq!(
        case("same_fmt.wav", wav(&same)).unwrap().sample_rate_hz,
        16000
    );
    let e = case(
        "two_fmt.wav",
        wav(&[fmt_chunk(16000, None), fmt_chunk(8000, None)]),
    );
    assert!(e
        .unwrap_err()
        .to_string()
        .contains("two fmt chunks that differ"));
    let e = case("ext20.wav", wav(&[fmt_chunk(16000, Some(20))])).unwrap_err();
    assert!(
        e.to_string().contains("20 valid bits in 16-bit samples"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
