//! `#[derive(Params)]`: a stage's parameter table written once, beside the fields.
//!
//! For a `#[serde(default, deny_unknown_fields)]` parameter struct it implements
//! `regionink_core::stage::ParamTable`: each field's `///` comment is the parameter's
//! documentation (what `regionink nodes` shows; the default comes from the struct's `Default`),
//! and a field attribute declares what validation checks and what the node writes:
//!
//! ```text
//! #[param(required)]            the node must set it (a blank path is an error)
//! #[param(min = 0.5, max = 1e4)] a number (or an Option of one) in that closed range
//! #[param(positive)]             a finite number > 0
//! #[param(writes = "PNG")]       a path the node writes (its effects; blank: nothing written)
//! ```

use proc_macro::TokenStream;
use proc_macro2::TokenStream as Tokens;
use quote::{ToTokens, quote};
use syn::{Data, DeriveInput, Fields, LitStr, Token, parse_macro_input};

/// One field's declarations.
#[derive(Default)]
struct Declared {
    required: bool,
    positive: bool,
    min: Option<f64>,
    max: Option<f64>,
    writes: Option<LitStr>,
}

/// `-`? followed by a number literal.
fn number(input: syn::parse::ParseStream) -> syn::Result<f64> {
    let negative = input.peek(Token![-]);
    if negative {
        input.parse::<Token![-]>()?;
    }
    let value = match input.parse::<syn::Lit>()? {
        syn::Lit::Float(f) => f.base10_parse::<f64>()?,
        syn::Lit::Int(i) => i.base10_parse::<f64>()?,
        other => return Err(syn::Error::new_spanned(other, "expected a number")),
    };
    Ok(if negative { -value } else { value })
}

fn declared(field: &syn::Field) -> syn::Result<Declared> {
    let mut d = Declared::default();
    for attr in field.attrs.iter().filter(|a| a.path().is_ident("param")) {
        attr.parse_nested_meta(|meta| {
            if meta.path.is_ident("required") {
                d.required = true;
            } else if meta.path.is_ident("positive") {
                d.positive = true;
            } else if meta.path.is_ident("min") {
                d.min = Some(number(meta.value()?)?);
            } else if meta.path.is_ident("max") {
                d.max = Some(number(meta.value()?)?);
            } else if meta.path.is_ident("writes") {
                d.writes = Some(meta.value()?.parse()?);
            } else {
                return Err(meta.error("expected `required`, `positive`, `min = N`, `max = N` or `writes = \"KIND\"`"));
            }
            Ok(())
        })?;
    }
    if d.min.is_some() != d.max.is_some() {
        return Err(syn::Error::new_spanned(field, "give both `min` and `max`"));
    }
    Ok(d)
}

/// The `///` lines of a field, joined into one paragraph.
fn doc_of(field: &syn::Field) -> String {
    let lines: Vec<String> = field
        .attrs
        .iter()
        .filter(|a| a.path().is_ident("doc"))
        .filter_map(|a| match &a.meta {
            syn::Meta::NameValue(nv) => match &nv.value {
                syn::Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) => Some(s.value().trim().to_string()),
                _ => None,
            },
            _ => None,
        })
        .collect();
    lines.join(" ").trim().to_string()
}

/// Derives `regionink_core::stage::ParamTable`; see the crate documentation.
#[proc_macro_derive(Params, attributes(param))]
pub fn derive_params(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    match expand(&input) {
        Ok(tokens) => tokens.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

fn expand(input: &DeriveInput) -> syn::Result<Tokens> {
    let Data::Struct(data) = &input.data else {
        return Err(syn::Error::new_spanned(input, "derive(Params) needs a struct with named fields"));
    };
    let Fields::Named(fields) = &data.fields else {
        return Err(syn::Error::new_spanned(input, "derive(Params) needs a struct with named fields"));
    };
    let core = quote!(::regionink_core::stage);
    let (mut docs, mut checks, mut writes) = (Vec::new(), Vec::new(), Vec::new());
    for field in &fields.named {
        let ident = field.ident.as_ref().expect("named field");
        let name = ident.to_string();
        let d = declared(field)?;
        let doc = doc_of(field);
        if doc.is_empty() {
            return Err(syn::Error::new_spanned(field, "a parameter needs a `///` comment: it is its documentation"));
        }
        let ty = field.ty.to_token_stream().to_string().replace(' ', "");
        let required = d.required;
        let range = match (d.min, d.max) {
            (Some(lo), Some(hi)) => {
                checks.push(quote!(#core::check_range(&mut issues, #name, &self.#ident, #lo, #hi);));
                quote!(Some((#lo, #hi)))
            }
            _ => quote!(None),
        };
        if d.positive {
            checks.push(quote!(#core::check_positive(&mut issues, #name, &self.#ident);));
        }
        if let Some(kind) = &d.writes {
            writes.push(quote!((#name, self.#ident.as_str())));
            if required {
                checks.push(quote!(issues.extend(#core::path_issues(#name, &self.#ident, #kind));));
            }
        }
        docs.push(quote!(#core::ParamDoc { name: #name, doc: #doc, required: #required, range: #range, ty: #ty }));
    }
    let ident = &input.ident;
    let (impl_generics, ty_generics, where_clause) = input.generics.split_for_impl();
    Ok(quote! {
        impl #impl_generics #core::ParamTable for #ident #ty_generics #where_clause {
            fn param_docs() -> ::std::vec::Vec<#core::ParamDoc> {
                ::std::vec![#(#docs),*]
            }
            fn table_issues(&self) -> ::std::vec::Vec<#core::ParamIssue> {
                #[allow(unused_mut)]
                let mut issues = ::std::vec::Vec::new();
                #(#checks)*
                issues
            }
            fn written_files(&self) -> ::regionink_core::Effects {
                ::regionink_core::Effects::writes(&[#(#writes),*])
            }
        }
    })
}
