use fmscope_plant::*;
fn run(m:&Model, t:&str, d:f64)->Trace{ Simulation::new(m,&Procedure::parse(t).unwrap(),RunOptions{duration_s:Some(d),..Default::default()}).unwrap().run().unwrap() }
fn fitvar(t:&[f64], y:&[f64], f:f64)->f64{ // share of variance explained by sine at f
    let n=y.len() as f64; let mean=y.iter().sum::<f64>()/n;
    let (mut a,mut b)=(0.0,0.0); for i in 0..y.len(){ let w=2.0*std::f64::consts::PI*f*t[i]; a+= (y[i]-mean)*w.sin(); b+=(y[i]-mean)*w.cos(); }
    let (a,b)=(2.0*a/n,2.0*b/n); let var=y.iter().map(|v|(v-mean).powi(2)).sum::<f64>()/n; (a*a+b*b)/2.0/var }
fn main(){
    let a:Vec<String>=std::env::args().collect();
    let sets: Vec<(String,String)> = a.iter().skip(1).filter_map(|a| a.split_once('=').map(|(a,b)|(a.to_string(),b.to_string()))).collect();
    let base=Model::default_with(&std::env::var("S").unwrap_or("pressure_rate".into()),&["orifice_nonlinearity"]).unwrap();
    let m=Model::from_toml_with(&base.to_toml(),&sets,&["valve_stiction".to_string()]).unwrap();
    let tr=run(&m,"sine 1 0.25",4.0);
    let (t,v,dv)=(tr.column("t").unwrap(),tr.column("true_vel").unwrap(),tr.column("demand_vel").unwrap());
    let i0=t.iter().position(|&x|x>=1.0).unwrap();
    let stuck: Vec<bool>=v.iter().map(|x|x.abs()<0.1).collect();
    let frac=stuck[i0..].iter().filter(|&&s|s).count() as f64/(t.len()-i0) as f64;
    let mut br=vec![]; for i in i0+1..t.len(){ if stuck[i-1] && !stuck[i] { br.push(dv[i].abs()); } }
    let brm = br.iter().sum::<f64>()/br.len().max(1) as f64;
    println!("stuck frac {frac:.3}  breakaways {} mean |demand_vel| {brm:.3} deg/s  {:?}", br.len(), &br[..br.len().min(8)]);
    let tr=run(&m,"sine 1 30",3.0);
    let (p,d)=(tr.column("pos").unwrap(),tr.column("demand_pos").unwrap());
    let n=p.len(); let mp=p.iter().sum::<f64>()/n as f64; let md=d.iter().sum::<f64>()/n as f64;
    let c=p.iter().zip(d).map(|(a,b)|(a-mp)*(b-md)).sum::<f64>()/(p.iter().map(|a|(a-mp).powi(2)).sum::<f64>()*d.iter().map(|b|(b-md).powi(2)).sum::<f64>()).sqrt();
    println!("30deg corr {c:.5}");
    for amp in ["0.1","0.3"] { let tr=run(&m,&format!("inner-stiction 2 {amp}"),4.0); let (t,dp)=(tr.column("t").unwrap(),tr.column("dp").unwrap()); println!("inner {amp} V: explained {:.3}  dp std {:.3}", fitvar(&t[4000..],&dp[4000..],2.0), { let n=dp.len() as f64; let m=dp.iter().sum::<f64>()/n; (dp.iter().map(|x|(x-m).powi(2)).sum::<f64>()/n).sqrt()}); }
    for dither in ["0","0.1","0.3","0.5"] { let mut s2=sets.clone(); s2.push(("controller.dither_amp_v".into(),dither.into()));
        let m=Model::from_toml_with(&base.to_toml(),&s2,&["valve_stiction".to_string()]).unwrap(); let tr=run(&m,"sine 1 0.1",4.0);
        let (p,d)=(tr.column("pos").unwrap(),tr.column("demand_pos").unwrap()); let r=(p[4000..].iter().zip(&d[4000..]).map(|(a,b)|(a-b).powi(2)).sum::<f64>()/(p.len()-4000) as f64).sqrt(); println!("dither {dither} V rms err {r:.4} deg"); }
}
